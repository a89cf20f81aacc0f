//! The runs one invocation of `uavtraj batch` runs: the whole batch or a shard of it, generated
//! one at a time from `(SPEC, index)` and never listed.
//!
//! A batch may have up to [`MAX_RUNS`](super::MAX_RUNS) runs (2^53); what one invocation selects
//! is at most [`MAX_SELECTED_RUNS`] (10^6), because those runs are checked before the first one
//! starts and their records are summarized in memory. [`Selection::check`] is that check: it
//! builds each selected run's scenario, checks it and forgets it, so its memory does not grow
//! with the number of runs.

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use super::executor::ExecutorSurvey;
use super::spec::{BatchSpec, Shard, MAX_SELECTED_RUNS};
use super::BatchError;

/// Runs checked between two calls of the progress function of [`Selection::check`].
const PROGRESS_EVERY: usize = 1024;

/// The runs of a batch that one invocation runs: a shard (or the whole batch), at most
/// [`MAX_SELECTED_RUNS`].
#[derive(Debug, Clone, Copy)]
pub struct Selection<'a> {
    spec: &'a BatchSpec,
    shard: Shard,
    len: usize,
}

impl<'a> Selection<'a> {
    /// The runs of `shard` of `spec`.
    ///
    /// # Errors
    /// [`BatchError::TooManySelected`] when the shard holds more than [`MAX_SELECTED_RUNS`]
    /// runs, saying how many shards the batch needs.
    pub fn new(spec: &'a BatchSpec, shard: Shard) -> Result<Selection<'a>, BatchError> {
        let len = spec.shard_len(shard);
        if len > MAX_SELECTED_RUNS {
            let total = spec.run_count();
            return Err(BatchError::TooManySelected {
                shard: shard.to_string(),
                selected: len,
                total,
                limit: MAX_SELECTED_RUNS,
                min_shards: total.div_ceil(MAX_SELECTED_RUNS),
            });
        }
        Ok(Selection { spec, shard, len })
    }

    /// The SPEC.
    pub fn spec(&self) -> &'a BatchSpec {
        self.spec
    }

    /// The shard.
    pub fn shard(&self) -> Shard {
        self.shard
    }

    /// Number of runs selected.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no run is selected (a shard number above the batch's run count).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether run `index` is selected.
    pub fn contains(&self, index: usize) -> bool {
        index < self.spec.run_count() && self.shard.contains(index)
    }

    /// The selected run indices, in order, generated as they are taken.
    pub fn indices(&self) -> std::iter::StepBy<std::ops::Range<usize>> {
        self.spec.indices(self.shard)
    }

    /// Checks every selected run's scenario (its swept and drawn values included), on `threads`
    /// threads, and surveys the runs for the executor choice. Each scenario is built, checked and
    /// dropped: memory does not grow with the number of runs. `progress` is called from time to
    /// time with the number of runs checked so far (from any of the threads).
    ///
    /// The outcome does not depend on `threads`: the error is the one of the lowest invalid run
    /// index, and the survey names the lowest run that is not thread-safe.
    ///
    /// # Errors
    /// [`BatchError::InvalidRun`] for the first invalid run ([`super::Job::check`]);
    /// [`BatchError::ThreadPool`] if the threads cannot be started.
    pub fn check(
        &self,
        threads: usize,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Result<ExecutorSurvey, BatchError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .thread_name(|i| format!("uavtraj-check-{i}"))
            .build()?;
        let checked = AtomicUsize::new(0);
        // The lowest invalid index found so far: runs above it need no check.
        let first_invalid = AtomicUsize::new(usize::MAX);
        let (first, step) = (self.shard.index.saturating_sub(1), self.shard.count.max(1));
        let spec = self.spec;
        let found = pool.install(|| {
            (0..self.len)
                .into_par_iter()
                .map(|k| first + k * step)
                .fold(Found::default, |mut found, index| {
                    if index < first_invalid.load(Ordering::Relaxed) {
                        let job = spec.job(index);
                        match job.check() {
                            Ok(scenario) => found.survey.observe(index, scenario),
                            Err(e) => {
                                first_invalid.fetch_min(index, Ordering::Relaxed);
                                found = found.merge(Found {
                                    invalid: Some((index, e)),
                                    survey: ExecutorSurvey::default(),
                                });
                            }
                        }
                    }
                    let n = checked.fetch_add(1, Ordering::Relaxed) + 1;
                    if n.is_multiple_of(PROGRESS_EVERY) {
                        progress(n);
                    }
                    found
                })
                .reduce(Found::default, Found::merge)
        });
        progress(checked.load(Ordering::Relaxed));
        match found.invalid {
            Some((_, e)) => Err(e),
            None => Ok(found.survey),
        }
    }
}

/// What the check of a part of the selection found.
#[derive(Default)]
struct Found {
    /// The lowest invalid run and its error.
    invalid: Option<(usize, BatchError)>,
    survey: ExecutorSurvey,
}

impl Found {
    fn merge(self, other: Found) -> Found {
        let invalid = match (self.invalid, other.invalid) {
            (Some(a), Some(b)) => Some(if a.0 <= b.0 { a } else { b }),
            (a, b) => a.or(b),
        };
        Found {
            invalid,
            survey: self.survey.merge(other.survey),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn spec(text: &str) -> BatchSpec {
        BatchSpec::from_toml_str(text, Path::new(".")).unwrap()
    }

    #[test]
    fn a_shard_lists_the_runs_with_its_remainder() {
        // 3 × 7 = 21 runs; shard 2/4 holds 1, 5, 9, 13, 17 (counted by hand).
        let s = spec(
            "[[sweep]]\npath = \"obstacles[0].phase\"\nvalues = [0.0, 1.0, 2.0]\n\
             [monte_carlo]\ncount = 7\n",
        );
        let sel = Selection::new(&s, Shard { index: 2, count: 4 }).unwrap();
        assert_eq!(sel.indices().collect::<Vec<_>>(), vec![1, 5, 9, 13, 17]);
        assert_eq!(sel.len(), 5);
        assert!(sel.contains(13) && !sel.contains(14) && !sel.contains(21));
        // More shards than runs: the last ones are empty.
        let sel = Selection::new(
            &s,
            Shard {
                index: 30,
                count: 30,
            },
        )
        .unwrap();
        assert!(sel.is_empty() && sel.indices().next().is_none());
        let sel = Selection::new(
            &s,
            Shard {
                index: 21,
                count: 30,
            },
        )
        .unwrap();
        assert_eq!(sel.indices().collect::<Vec<_>>(), vec![20]);
    }

    #[test]
    fn the_first_invalid_run_is_reported_whatever_the_threads() {
        // Radius 0.5 then -1: runs 4..8 (grid point 1, 4 replicates each) are invalid.
        let s = spec(
            "[[sweep]]\npath = \"obstacles[0].radius\"\nvalues = [0.5, -1.0]\n\
             [monte_carlo]\ncount = 4\n",
        );
        let sel = Selection::new(&s, Shard::ALL).unwrap();
        for threads in [1, 2, 3] {
            match sel.check(threads, &|_| {}) {
                Err(BatchError::InvalidRun { index: 4, .. }) => {}
                other => panic!("{threads} threads: expected run 4 invalid, got {other:?}"),
            }
        }
        let sel = Selection::new(&s, Shard { index: 2, count: 3 }).unwrap();
        // Shard 2/3: runs 1, 4, 7; 4 is the first invalid one.
        match sel.check(2, &|_| {}) {
            Err(BatchError::InvalidRun { index: 4, .. }) => {}
            other => panic!("expected run 4 invalid, got {other:?}"),
        }
    }
}
