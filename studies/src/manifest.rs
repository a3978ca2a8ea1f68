//! What a Monte Carlo output folder (a shard, or a whole study) was made from, in `manifest.json` beside its
//! runs.csv: `saarti merge` combines shards only when their manifests agree (and `read_rows` refuses rows a
//! study never writes, naming the file and the line).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::StudyError;
use crate::output::{OutputError, write_text};

/// The manifest of one study folder.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub seed: u64,
    pub runs_per_cell: usize,
    /// FNV-1a (64 bit) of the base scenario's TOML, as hex.
    pub base_scenario_hash: String,
    /// The program that ran it (`CARGO_PKG_VERSION` of this crate).
    pub version: String,
    /// `K/N` of a shard, `1/1` for a whole study.
    pub shard: String,
}

/// FNV-1a, 64 bit: a stable hash of a text (the same on every machine and build).
pub fn fnv1a(text: &str) -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in text.bytes() {
        hash ^= u64::from(byte);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{hash:016x}")
}

impl Manifest {
    pub fn new(base_toml: &str, seed: u64, runs_per_cell: usize, shard: (usize, usize)) -> Self {
        Self {
            seed,
            runs_per_cell,
            base_scenario_hash: fnv1a(base_toml),
            version: env!("CARGO_PKG_VERSION").to_string(),
            shard: format!("{}/{}", shard.0, shard.1),
        }
    }

    pub fn write(&self, dir: &Path) -> Result<(), OutputError> {
        let path = dir.join("manifest.json");
        let text = serde_json::to_string_pretty(self).map_err(|e| OutputError::Write {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        write_text(&path, &(text + "\n"))
    }

    pub fn read(dir: &Path) -> Result<Self, StudyError> {
        let path = dir.join("manifest.json");
        let shard_error = |message: String| StudyError::Shard {
            path: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(&path)
            .map_err(|e| shard_error(format!("cannot read it ({e}); every shard writes one")))?;
        serde_json::from_str(&text).map_err(|e| shard_error(format!("not a manifest: {e}")))
    }

    /// Whether two folders hold parts of one study (everything but the shard agrees).
    fn same_study(&self, other: &Manifest) -> Result<(), String> {
        let differs = |what: &str, a: &dyn std::fmt::Display, b: &dyn std::fmt::Display| {
            Err(format!("{what} {a} here, {b} in the first shard"))
        };
        if self.seed != other.seed {
            return differs("seed", &self.seed, &other.seed);
        }
        if self.runs_per_cell != other.runs_per_cell {
            return differs("runs per cell", &self.runs_per_cell, &other.runs_per_cell);
        }
        if self.base_scenario_hash != other.base_scenario_hash {
            return differs(
                "base scenario (hash)",
                &self.base_scenario_hash,
                &other.base_scenario_hash,
            );
        }
        if self.version != other.version {
            return differs("program version", &self.version, &other.version);
        }
        Ok(())
    }
}

/// The manifests of the folders of one merge: all of one study, and that study the one `merge` was asked for
/// (`seed`, `runs_per_cell`).
pub fn check_shards(dirs: &[&Path], seed: u64, runs_per_cell: usize) -> Result<(), StudyError> {
    let mut first: Option<Manifest> = None;
    for dir in dirs {
        let manifest = Manifest::read(dir)?;
        let path = dir.join("manifest.json").display().to_string();
        if manifest.seed != seed || manifest.runs_per_cell != runs_per_cell {
            return Err(StudyError::Shard {
                path,
                message: format!(
                    "seed {} and {} runs per cell, merge was asked for seed {seed} and {runs_per_cell}",
                    manifest.seed, manifest.runs_per_cell
                ),
            });
        }
        match &first {
            None => first = Some(manifest),
            Some(f) => manifest
                .same_study(f)
                .map_err(|message| StudyError::Shard { path, message })?,
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manifests_of_different_studies_do_not_merge() {
        let a = Manifest::new("x = 1", 2019, 100, (1, 2));
        assert!(a.same_study(&Manifest::new("x = 1", 2019, 100, (2, 2))).is_ok());
        assert!(a.same_study(&Manifest::new("x = 2", 2019, 100, (2, 2))).is_err());
        assert!(a.same_study(&Manifest::new("x = 1", 7, 100, (2, 2))).is_err());
        assert_eq!(fnv1a(""), "cbf29ce484222325");
    }
}
