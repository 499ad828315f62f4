//! `--shard K/N`: splitting a range's frames between processes (by hand or from a Slurm
//! job array or an indexed job).

use crate::anim::FrameRange;

/// `--shard K/N`: this process renders the frames whose index `i` has `i % N == K`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// `K`, in `0..N`.
    pub index: u32,
    /// `N`, >= 1.
    pub count: u32,
}

impl Shard {
    /// The whole range in one process (`0/1`).
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `K/N` with `0 <= K < N`.
    pub fn parse(text: &str) -> std::result::Result<Shard, String> {
        let (k, n) = text.split_once('/').ok_or_else(|| {
            format!("--shard `{text}` is not of the form K/N (e.g. 0/4: the first of 4 shards)")
        })?;
        let number = |s: &str, what: &str| {
            s.trim().parse::<u32>().map_err(|_| {
                format!(
                    "--shard `{text}`: {what} `{}` is not a whole number >= 0",
                    s.trim()
                )
            })
        };
        let (index, count) = (number(k, "K")?, number(n, "N")?);
        if count == 0 {
            return Err(format!(
                "--shard `{text}`: N must be at least 1 (it is the number of shards)"
            ));
        }
        if index >= count {
            return Err(format!(
                "--shard `{text}`: K must be less than N (shards are numbered 0 to {}); with Slurm, pass $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT for an array `--array=0-{}`",
                count - 1,
                count - 1
            ));
        }
        Ok(Shard { index, count })
    }

    /// `--shard auto` (or `auto/N`): the shard of this task of a Slurm job array
    /// (`SLURM_ARRAY_TASK_ID` among `SLURM_ARRAY_TASK_MIN`, `_MAX`, `_STEP`, `_COUNT`) or of a
    /// Kubernetes indexed job (`JOB_COMPLETION_INDEX`, with `N` its completions). `env` looks
    /// up an environment variable. A layout in which some shard has no task (an array such as
    /// `--array=1,3,8`, or a task outside the array's step) is refused: its frames would never
    /// be rendered.
    pub fn from_env(
        spec: &str,
        env: impl Fn(&str) -> Option<String>,
    ) -> std::result::Result<Shard, String> {
        let count_given = match spec.strip_prefix("auto") {
            Some("") => None,
            Some(rest) => match rest.strip_prefix('/').map(|n| n.trim().parse::<u32>()) {
                Some(Ok(n)) if n >= 1 => Some(n),
                _ => {
                    return Err(format!(
                        "--shard `{spec}`: expected `auto` or `auto/N` with N >= 1"
                    ));
                }
            },
            None => return Err(format!("--shard `{spec}` is not `auto`")),
        };
        let number =
            |name: &str| -> std::result::Result<Option<u32>, String> {
                match env(name) {
                    None => Ok(None),
                    Some(v) => v.trim().parse::<u32>().map(Some).map_err(|_| {
                        format!("--shard auto: {name}=`{v}` is not a whole number >= 0")
                    }),
                }
            };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let max = number("SLURM_ARRAY_TASK_MAX")?;
            let count = number("SLURM_ARRAY_TASK_COUNT")?;
            let (Some(max), Some(count)) = (max, count) else {
                return Err("--shard auto: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_MAX or SLURM_ARRAY_TASK_COUNT is not; give --shard K/N".into());
            };
            // The tasks are min, min + step, …, max: one per shard, when there are exactly
            // `count` of them (an array like `1,3,8` has gaps the shards cannot express).
            let tasks = (max
                .checked_sub(min)
                .ok_or("--shard auto: SLURM_ARRAY_TASK_MAX is below SLURM_ARRAY_TASK_MIN")?
                / step)
                + 1;
            if tasks != count || (max - min) % step != 0 {
                return Err(format!(
                    "--shard auto: the job array (tasks {min} to {max}, step {step}, {count} tasks) is not evenly spaced, so some frames would belong to no task; submit an array like `--array=0-{}` or `--array={min}-{max}:{step}` with every step present",
                    count.saturating_sub(1)
                ));
            }
            if id < min || id > max || (id - min) % step != 0 {
                return Err(format!(
                    "--shard auto: task {id} is not one of the array's tasks {min}, {}, …, {max}",
                    min + step
                ));
            }
            if let Some(n) = count_given
                && n != count
            {
                return Err(format!(
                    "--shard auto/{n}: the job array has {count} tasks, not {n}"
                ));
            }
            return Ok(Shard {
                index: (id - min) / step,
                count,
            });
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let Some(count) = count_given else {
                return Err("--shard auto: in an indexed job (JOB_COMPLETION_INDEX is set), give the job's completions as `--shard auto/N`".into());
            };
            if index >= count {
                return Err(format!(
                    "--shard auto/{count}: JOB_COMPLETION_INDEX={index} is not below {count}; N must be the job's completions"
                ));
            }
            return Ok(Shard { index, count });
        }
        Err("--shard auto: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set; run it as a task of a Slurm job array or an indexed job, or give --shard K/N".into())
    }

    /// Whether frame `frame` belongs to this shard.
    pub fn owns(&self, frame: u32) -> bool {
        frame % self.count == self.index
    }
}

/// The frames of `range` that `shard` renders, in increasing order.
pub fn shard_frames(range: FrameRange, shard: Shard) -> Vec<u32> {
    (range.start..range.end)
        .filter(|&f| shard.owns(f))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_auto_follows_slurm_arrays_and_refuses_gaps() {
        let slurm = |vars: &'static [(&'static str, &'static str)]| {
            move |name: &str| {
                vars.iter()
                    .find(|(k, _)| *k == name)
                    .map(|(_, v)| v.to_string())
            }
        };
        // `--array=0-7:2`: tasks 0, 2, 4, 6 are shards 0..4 of 4.
        let stepped = |id| {
            let vars: &'static [(&str, &str)] = match id {
                "4" => &[
                    ("SLURM_ARRAY_TASK_ID", "4"),
                    ("SLURM_ARRAY_TASK_MIN", "0"),
                    ("SLURM_ARRAY_TASK_MAX", "6"),
                    ("SLURM_ARRAY_TASK_STEP", "2"),
                    ("SLURM_ARRAY_TASK_COUNT", "4"),
                ],
                _ => &[
                    ("SLURM_ARRAY_TASK_ID", "3"),
                    ("SLURM_ARRAY_TASK_MIN", "0"),
                    ("SLURM_ARRAY_TASK_MAX", "6"),
                    ("SLURM_ARRAY_TASK_STEP", "2"),
                    ("SLURM_ARRAY_TASK_COUNT", "4"),
                ],
            };
            slurm(vars)
        };
        assert_eq!(
            Shard::from_env("auto", stepped("4")),
            Ok(Shard { index: 2, count: 4 })
        );
        assert!(Shard::from_env("auto", stepped("3")).is_err());
        // `--array=1-4`: task 4 is the last of 4 shards.
        let one_based = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(
            Shard::from_env("auto", one_based),
            Ok(Shard { index: 3, count: 4 })
        );
        // `--array=1,3,8`: 3 tasks spread over 1..8 leave shards without a task.
        let gaps = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "8"),
            ("SLURM_ARRAY_TASK_STEP", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]);
        assert!(
            Shard::from_env("auto", gaps)
                .unwrap_err()
                .contains("not evenly spaced")
        );
        let indexed = slurm(&[("JOB_COMPLETION_INDEX", "5")]);
        assert_eq!(
            Shard::from_env("auto/8", indexed),
            Ok(Shard { index: 5, count: 8 })
        );
        assert!(Shard::from_env("auto", slurm(&[("JOB_COMPLETION_INDEX", "5")])).is_err());
        assert!(Shard::from_env("auto", slurm(&[])).is_err());
    }

    #[test]
    fn shards_parse_and_reject_bad_input() {
        assert_eq!(Shard::parse("1/3"), Ok(Shard { index: 1, count: 3 }));
        assert!(Shard::parse("3/3").is_err());
        assert!(Shard::parse("0/0").is_err());
        assert!(Shard::parse("1").is_err());
        assert!(Shard::parse("a/2").is_err());
        assert!(Shard::parse("-1/2").is_err());
    }
}
