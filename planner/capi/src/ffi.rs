//! Checked conversions of raw C arguments: every pointer is tested for NULL, every number for
//! finiteness, every output buffer against its stated length, before anything is written.

use crate::error::CapiError;

/// A handle behind a pointer, or [`CapiError::NullPointer`].
///
/// # Safety
/// `ptr` must be NULL or point to a live `T` that nothing else accesses during `'a`.
pub(crate) unsafe fn handle<'a, T>(
    ptr: *mut T,
    name: &'static str,
) -> Result<&'a mut T, CapiError> {
    if ptr.is_null() {
        return Err(CapiError::NullPointer(name));
    }
    // SAFETY: not NULL, and live and unaliased by the caller's contract.
    Ok(unsafe { &mut *ptr })
}

/// `len` values from `ptr` (an empty slice when `len == 0`, whatever `ptr` is).
///
/// # Safety
/// `ptr` must be NULL or valid for reads of `len` values.
pub(crate) unsafe fn input<'a>(
    ptr: *const f64,
    len: usize,
    name: &'static str,
) -> Result<&'a [f64], CapiError> {
    if len == 0 {
        return Ok(&[]);
    }
    if ptr.is_null() {
        return Err(CapiError::NullPointer(name));
    }
    // SAFETY: not NULL and valid for `len` reads by the caller's contract.
    let s = unsafe { std::slice::from_raw_parts(ptr, len) };
    if let Some(i) = s.iter().position(|v| !v.is_finite()) {
        return Err(CapiError::invalid(format!(
            "`{name}[{i}]` must be finite, got {}",
            s[i]
        )));
    }
    Ok(s)
}

/// Like [`input`], but NULL means "not given".
///
/// # Safety
/// As [`input`].
pub(crate) unsafe fn optional_input<'a>(
    ptr: *const f64,
    len: usize,
    name: &'static str,
) -> Result<Option<&'a [f64]>, CapiError> {
    if ptr.is_null() {
        return Ok(None);
    }
    // SAFETY: forwarded contract.
    unsafe { input(ptr, len, name) }.map(Some)
}

/// Three finite values from `ptr`.
///
/// # Safety
/// `ptr` must be NULL or valid for reads of 3 values.
pub(crate) unsafe fn vec3(ptr: *const f64, name: &'static str) -> Result<[f64; 3], CapiError> {
    if ptr.is_null() {
        return Err(CapiError::NullPointer(name));
    }
    // SAFETY: forwarded contract (3 values).
    let s = unsafe { input(ptr, 3, name) }?;
    Ok([s[0], s[1], s[2]])
}

/// A checked finite scalar.
pub(crate) fn finite(v: f64, name: &'static str) -> Result<f64, CapiError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(CapiError::invalid(format!(
            "`{name}` must be finite, got {v}"
        )))
    }
}

/// An output buffer of stated length `len` that must hold `needed` values.
///
/// # Safety
/// `ptr` must be NULL or valid for writes of `len` values, and not alias any input of the call.
pub(crate) unsafe fn output<'a>(
    ptr: *mut f64,
    len: usize,
    needed: usize,
    name: &'static str,
) -> Result<&'a mut [f64], CapiError> {
    if ptr.is_null() {
        return Err(CapiError::NullPointer(name));
    }
    if len < needed {
        return Err(CapiError::BufferTooShort { name, len, needed });
    }
    // SAFETY: not NULL, valid for `len >= needed` writes by the caller's contract.
    Ok(unsafe { std::slice::from_raw_parts_mut(ptr, needed) })
}

/// Like [`output`], but NULL means "not wanted".
///
/// # Safety
/// As [`output`].
pub(crate) unsafe fn optional_output<'a>(
    ptr: *mut f64,
    len: usize,
    needed: usize,
    name: &'static str,
) -> Result<Option<&'a mut [f64]>, CapiError> {
    if ptr.is_null() {
        return Ok(None);
    }
    // SAFETY: forwarded contract.
    unsafe { output(ptr, len, needed, name) }.map(Some)
}

/// Writes `value` through `ptr`.
///
/// # Safety
/// `ptr` must be NULL or valid for a write of one `T`.
pub(crate) unsafe fn write<T>(ptr: *mut T, value: T, name: &'static str) -> Result<(), CapiError> {
    if ptr.is_null() {
        return Err(CapiError::NullPointer(name));
    }
    // SAFETY: not NULL and valid for one write by the caller's contract; `write` does not read or
    // drop the old (possibly uninitialized) value.
    unsafe { ptr.write(value) };
    Ok(())
}

/// The 3-vectors of a flat `[x0, y0, z0, x1, ...]` slice.
pub(crate) fn triples(s: &[f64]) -> impl Iterator<Item = [f64; 3]> + '_ {
    s.chunks_exact(3).map(|c| [c[0], c[1], c[2]])
}
