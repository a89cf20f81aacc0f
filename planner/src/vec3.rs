//! Arithmetic on 3-vectors `[T; 3]`, written once for the whole workspace: positions, velocities
//! and controls are plain arrays, and the obstacle constraints use the same functions over dual
//! numbers.
//!
//! The sums run in the order `x, y, z`, so `norm(sub(a, b))` is bit for bit the distance the
//! hand-written `((a₀ − b₀)² + (a₁ − b₁)² + (a₂ − b₂)²)^½` gave.

use std::ops::{Add, Mul, Sub};

/// `a + b`.
pub fn add<T: Copy + Add<Output = T>>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a − b`.
pub fn sub<T: Copy + Sub<Output = T>>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `s a`.
pub fn scale<T: Copy + Mul<Output = T>>(a: [T; 3], s: T) -> [T; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `a · b`.
pub fn dot<T: Copy + Add<Output = T> + Mul<Output = T>>(a: [T; 3], b: [T; 3]) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `‖a‖`.
pub fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// `‖a − b‖`.
pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm(sub(a, b))
}

/// `a + s (b − a)`.
pub fn lerp(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    add(a, scale(sub(b, a), s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_operations_on_a_pythagorean_quadruple() {
        // 1² + 4² + 8² = 9².
        let a = [2.0, 5.0, 9.0];
        let b = [1.0, 1.0, 1.0];
        assert_eq!(sub(a, b), [1.0, 4.0, 8.0]);
        assert_eq!(add(a, b), [3.0, 6.0, 10.0]);
        assert_eq!(scale(a, 2.0), [4.0, 10.0, 18.0]);
        assert_eq!(dot(a, b), 16.0);
        assert_eq!(dist(a, b), 9.0);
        assert_eq!(norm([0.0, -3.0, 4.0]), 5.0);
        assert_eq!(lerp(b, a, 0.5), [1.5, 3.0, 5.0]);
    }

    #[test]
    fn the_distance_is_the_hand_written_formula_bit_for_bit() {
        let (a, b): ([f64; 3], [f64; 3]) = ([0.1, -0.7, 1.3], [2.9, 0.37, -0.11]);
        let hand = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        assert_eq!(dist(a, b).to_bits(), hand.to_bits());
    }
}
