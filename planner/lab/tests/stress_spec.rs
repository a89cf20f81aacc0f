//! The stress batch's SPEC (`scenarios/stress.batch.toml`, issue 15) expands to what its text says,
//! and `when_present` draws apply exactly to the runs whose obstacle set has the field.

use lab::batch::BatchSpec;
use sim::scenario::ObstacleMotion;
use std::path::Path;

#[test]
fn the_stress_batch_is_1000_valid_runs_with_draws_only_where_their_field_exists() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/stress.batch.toml");
    let spec = BatchSpec::from_file(&path).unwrap();
    // 4 obstacle sets × 250 draws.
    assert_eq!(spec.run_count(), 1000);
    let mut per_set = [0usize; 4];
    for i in 0..spec.run_count() {
        let job = spec.job(i);
        let s = job.check().unwrap_or_else(|e| panic!("run {i}: {e}"));
        let kinds: Vec<&str> = s
            .obstacles
            .iter()
            .map(|o| match o.motion {
                ObstacleMotion::Static { .. } => "static",
                ObstacleMotion::Line { .. } => "line",
                ObstacleMotion::Circle { .. } => "circle",
                ObstacleMotion::Waypoints { .. } => "waypoints",
            })
            .collect();
        // Counted from the SPEC's text: 4 draws every run has (the circle's speed and phase,
        // noise, delay), 4 for a line (start x, y; velocity x, y), 2 for a patrol (speed, corner).
        let (set, expected) = match kinds.as_slice() {
            ["circle"] => (0, 4),
            ["circle", "line"] => (1, 8),
            ["circle", "waypoints"] => (2, 6),
            ["circle", "line", "waypoints"] => (3, 10),
            other => panic!("run {i}: unexpected obstacle set {other:?}"),
        };
        per_set[set] += 1;
        assert_eq!(job.draws.len(), expected, "run {i}: {:?}", job.draws);
        // The draws landed in the scenario: the line's velocity and the patrol's speed are the drawn
        // numbers, not the set's placeholders.
        for (k, o) in s.obstacles.iter().enumerate() {
            match &o.motion {
                ObstacleMotion::Line { velocity, .. } => {
                    assert_eq!(
                        velocity[0],
                        job.draws[&format!("obstacles[{k}].velocity[0]")]
                    );
                }
                ObstacleMotion::Waypoints { speed, .. } => {
                    assert_eq!(*speed, job.draws[&format!("obstacles[{k}].speed")]);
                }
                _ => {}
            }
        }
        // Run ids do not need the scenario built, and agree with the built job's.
        assert_eq!(spec.run_id(i), job.id);
    }
    assert_eq!(per_set, [250; 4]);
}
