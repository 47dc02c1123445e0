//! `quadsim batch merge`: the slices' outputs joined into what one run writes.

use std::path::{Path, PathBuf};

use anyhow::Result;

use quad_sim::record::atomic::StagingDir;

use super::report::summarise;
use super::runs::{for_each_run, RunsWriter};
use super::{emit, read_json, write_json, MergeError, ShardInfo, SweepInfo};

/// Joins the shards' outputs into `out`.
pub(super) fn merge(out: &Path, dirs: &[PathBuf]) -> Result<()> {
    let mut shards: Vec<(ShardInfo, SweepInfo, &PathBuf)> = Vec::with_capacity(dirs.len());
    for dir in dirs {
        let shard: ShardInfo = read_json(&dir.join("shard.json"))?;
        let info: SweepInfo = read_json(&dir.join("sweep.json"))?;
        shards.push((shard, info, dir));
    }
    shards.sort_by_key(|(s, _, _)| s.shard.index);
    let info = shards[0].1.clone();
    let count = shards[0].0.shard.count;
    for (i, (shard, other, dir)) in shards.iter().enumerate() {
        if *other != info {
            return Err(MergeError::Mismatch(format!(
                "{} is a slice of another sweep (fingerprint {}, not {})",
                dir.display(),
                other.fingerprint,
                info.fingerprint
            ))
            .into());
        }
        if shard.shard.count != count || shard.shard.index != i {
            return Err(MergeError::Mismatch(format!(
                "expected slices 0..{count} of {count} once each; slice {} is {} of {} ({})",
                i,
                shard.shard.index,
                shard.shard.count,
                dir.display()
            ))
            .into());
        }
        if shard.shard.range(info.flights) != (shard.first_flight..shard.first_flight + shard.flights) {
            return Err(MergeError::Mismatch(format!("{}: shard.json does not match its slice", dir.display())).into());
        }
    }
    if shards.len() != count {
        return Err(MergeError::Mismatch(format!("{} of {count} slices given", shards.len())).into());
    }
    let staging = StagingDir::create(out, "quadsim-batch")?;
    write_json(&staging.file("sweep.json"), &info)?;
    let mut runs = RunsWriter::create(&staging.file("runs.csv"))?;
    let mut expected = 0usize;
    for (_, _, dir) in &shards {
        let mut written = Ok(());
        for_each_run(&dir.join("runs.csv"), |row| {
            if row.flight != expected {
                return Err(format!("flight {} where flight {expected} was expected", row.flight));
            }
            expected += 1;
            // A write error is an output error (exit 4), not the shard's.
            written = runs.write(&row);
            written.as_ref().map_err(ToString::to_string).copied()
        })?;
        written?;
    }
    if expected != info.flights {
        return Err(MergeError::Mismatch(format!("the slices hold {expected} of {} flights", info.flights)).into());
    }
    runs.finish()?;
    let mut names = vec!["sweep.json".to_owned(), "runs.csv".to_owned()];
    names.extend(summarise(staging.path(), &info)?);
    staging.commit(&names, "sweep.json")?;
    emit(&format!(
        "sweep `{}`: {} flights from {count} slices\nwrote to {}: {}\n",
        info.sweep,
        info.flights,
        out.display(),
        names.join(", ")
    ))
}
