//! Which runs of a grid one process does: a shard `index` of `count`, given
//! on the command line or read from a Slurm job array or a Kubernetes
//! Indexed Job.

/// Which runs of the grid this process does: the grid's runs taken in the
/// order of their ids and dealt out in turn, the k-th to shard `k mod
/// count`, so that each of the `count` shards gets `⌊R/count⌋` or
/// `⌈R/count⌉` of the grid's `R` runs. (Every shard expands the same grid,
/// which `grid.toml` holds it to, and so deals the same hand. The first
/// rule, `hash(run_id) mod count`, gave the 12 runs of `scripts/slurm-test`
/// 7, 3, 2 and 0 runs in 4 shards: the array's wall time that of the 7.)
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

/// Why the shard could not be decided.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    #[error("{name}={value} is not a whole number")]
    NotANumber { name: &'static str, value: String },
    #[error("{0}")]
    Missing(&'static str),
    #[error("SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}")]
    BelowMin { id: u64, min: u64 },
    #[error("shard index {index} is not below the shard count {count}")]
    OutOfRange { index: u64, count: u64 },
}

impl Shard {
    /// Whether this shard runs each of the grid's runs `run_ids` (in grid
    /// order; distinct).
    pub fn owned(&self, run_ids: &[String]) -> Vec<bool> {
        let mut by_id: Vec<usize> = (0..run_ids.len()).collect();
        by_id.sort_by(|&a, &b| run_ids[a].cmp(&run_ids[b]));
        let mut owned = vec![false; run_ids.len()];
        for (k, &i) in by_id.iter().enumerate() {
            owned[i] = k as u64 % self.count == self.index;
        }
        owned
    }

    /// The shard from `--shard-index`/`--shard-count` (both or neither), else
    /// from the environment `var`: a Slurm job array (`SLURM_ARRAY_TASK_ID`,
    /// `_MIN`, `_STEP`, `_COUNT`; index = (ID − MIN)/STEP) or a Kubernetes
    /// Indexed Job (`JOB_COMPLETION_INDEX`, with the count in
    /// `UNSPOOL_SHARD_COUNT`); `None`: the whole grid.
    pub fn resolve(
        flags: Option<(u64, u64)>,
        var: impl Fn(&str) -> Option<String>,
    ) -> Result<Option<Shard>, ShardError> {
        let number = |name: &'static str| -> Result<Option<u64>, ShardError> {
            var(name)
                .map(|value| {
                    value.trim().parse().map_err(|_| ShardError::NotANumber {
                        name,
                        value: value.clone(),
                    })
                })
                .transpose()
        };
        let (index, count) = if let Some(flags) = flags {
            flags
        } else if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let count = number("SLURM_ARRAY_TASK_COUNT")?.ok_or(ShardError::Missing(
                "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not",
            ))?;
            if id < min {
                return Err(ShardError::BelowMin { id, min });
            }
            ((id - min) / step, count)
        } else if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = number("UNSPOOL_SHARD_COUNT")?.ok_or(ShardError::Missing(
                "JOB_COMPLETION_INDEX is set: set UNSPOOL_SHARD_COUNT to the Job's completions",
            ))?;
            (index, count)
        } else {
            return Ok(None);
        };
        if count == 0 || index >= count {
            return Err(ShardError::OutOfRange { index, count });
        }
        Ok(Some(Shard { index, count }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |name| {
            pairs
                .iter()
                .find(|(k, _)| *k == name)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn each_run_is_in_one_shard_and_the_shards_are_even() {
        // run ids as the grid has them: hex digests, in no particular order
        let ids: Vec<String> = (0..14u64)
            .map(|k| format!("{:012x}", k.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 16))
            .collect();
        let count = 4;
        let owned: Vec<Vec<bool>> = (0..count)
            .map(|index| Shard { index, count }.owned(&ids))
            .collect();
        for i in 0..ids.len() {
            assert_eq!(owned.iter().filter(|o| o[i]).count(), 1, "run {i}");
        }
        let sizes: Vec<usize> = owned
            .iter()
            .map(|o| o.iter().filter(|&&x| x).count())
            .collect();
        assert_eq!(sizes, [4, 4, 3, 3]);
        // the grid's order does not matter, only its runs
        let mut reversed = ids.clone();
        reversed.reverse();
        let shard = Shard { index: 1, count };
        let mut again = shard.owned(&reversed);
        again.reverse();
        assert_eq!(again, shard.owned(&ids));
    }

    #[test]
    fn shards_come_from_the_flags_a_slurm_array_or_an_indexed_job() {
        assert_eq!(Shard::resolve(None, env(&[])), Ok(None));
        assert_eq!(
            Shard::resolve(Some((1, 3)), env(&[("JOB_COMPLETION_INDEX", "0")])),
            Ok(Some(Shard { index: 1, count: 3 }))
        );
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", "14"),
            ("SLURM_ARRAY_TASK_MIN", "10"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        assert_eq!(
            Shard::resolve(None, env(&slurm)),
            Ok(Some(Shard { index: 2, count: 4 }))
        );
        let k8s = [("JOB_COMPLETION_INDEX", "2"), ("UNSPOOL_SHARD_COUNT", "3")];
        assert_eq!(
            Shard::resolve(None, env(&k8s)),
            Ok(Some(Shard { index: 2, count: 3 }))
        );
        assert!(matches!(
            Shard::resolve(None, env(&[("JOB_COMPLETION_INDEX", "x")])),
            Err(ShardError::NotANumber { .. })
        ));
        assert!(matches!(
            Shard::resolve(Some((3, 3)), env(&[])),
            Err(ShardError::OutOfRange { .. })
        ));
        assert!(matches!(
            Shard::resolve(None, env(&[("SLURM_ARRAY_TASK_ID", "1")])),
            Err(ShardError::Missing(_))
        ));
    }
}
