//! The agents' files (spec §5.1): predator checkpoints and the opponent data D, sealed by the
//! bus codec (versioned, checksummed; DESIGN.md invariant 5) and written atomically. A
//! truncated, corrupt or foreign file is refused with an error naming the file.

use std::path::{Path, PathBuf};

use memas_bus::files::write_atomic;
use memas_bus::{seal, unseal, FileError};
use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::predator::{Instance, Predator, PredatorCheckpoint};
use crate::queries::QueryLog;
use crate::scenario::{AgentScenario, Opponents, PredatorPolicy};

/// How a setting that trains on each predator's instances is spelled (error messages).
fn split_name(o: Opponents) -> &'static str {
    if o == Opponents::Indexed {
        "indexed"
    } else {
        "apart"
    }
}

/// Sealed-file tag and version of a predator checkpoint.
pub const PREDATOR_TAG: [u8; 4] = *b"PRED";
pub const PREDATOR_VERSION: u16 = 1;
/// Sealed-file tag and version of a navigator's query log.
pub const QUERIES_TAG: [u8; 4] = *b"QLOG";
pub const QUERIES_VERSION: u16 = 1;
/// Sealed-file tag and version of opponent data.
pub const OPPONENT_TAG: [u8; 4] = *b"OPPD";
pub const OPPONENT_VERSION: u16 = 2;

/// The opponent data D: every recorded ⟨S, A, R⟩, predators in index order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpponentData {
    pub seed: u64,
    /// Recording missions.
    pub missions: u64,
    pub instances: Vec<Instance>,
    /// How many of `instances` each predator recorded, in predator order (they are stored one
    /// predator after the other); empty when not known (files of version 1, before predators
    /// were told apart).
    pub per_predator: Vec<u64>,
}

/// Version 1 of the opponent data: no `per_predator`.
#[derive(Deserialize)]
struct OpponentDataV1 {
    seed: u64,
    missions: u64,
    instances: Vec<Instance>,
}

impl OpponentData {
    /// The instances of predator `k`, or `None` when the file does not say which are whose.
    pub fn of_predator(&self, k: usize) -> Option<&[Instance]> {
        let start = self
            .per_predator
            .get(..k)?
            .iter()
            .try_fold(0usize, |s, n| s.checked_add(usize::try_from(*n).ok()?))?;
        let end = start.checked_add(usize::try_from(*self.per_predator.get(k)?).ok()?)?;
        self.instances.get(start..end)
    }

    /// What candidates of `opponents` are trained on: all of D, or each of `predators`
    /// predators' instances; the error says why D cannot be told apart (`path` names it).
    pub fn segments(
        &self,
        opponents: Opponents,
        predators: usize,
        path: &str,
    ) -> Result<Vec<&[Instance]>, String> {
        match opponents {
            Opponents::Pooled => Ok(vec![&self.instances[..]]),
            Opponents::Apart | Opponents::Indexed => match self.by_predator() {
                Some(s) if s.len() == predators => Ok(s),
                Some(s) => Err(format!(
                    "navigator.prediction.opponents = {:?}: {path} holds the instances of {} predators, the scenario has {predators}",
                    split_name(opponents),
                    s.len()
                )),
                None => Err(format!(
                    "navigator.prediction.opponents = {:?}: {path} does not say which instances are whose (recorded by an earlier build: run `memas train-predators` again)",
                    split_name(opponents),
                )),
            },
        }
    }

    /// The instances per predator, in predator order (`None` as [`Self::of_predator`]).
    pub fn by_predator(&self) -> Option<Vec<&[Instance]>> {
        if self.per_predator.is_empty() {
            return None;
        }
        (0..self.per_predator.len())
            .map(|k| self.of_predator(k))
            .collect()
    }
}

/// Predator `id`'s checkpoint file in `dir`.
pub fn predator_path(dir: &Path, id: usize) -> PathBuf {
    dir.join(format!("predator-{id}.ckpt"))
}

/// Predator `id`'s recorded instances in `dir`.
pub fn instances_path(dir: &Path, id: usize) -> PathBuf {
    dir.join(format!("predator-{id}.instances"))
}

/// Navigator `index`'s query log in `dir`.
pub fn queries_path(dir: &Path, index: usize) -> PathBuf {
    dir.join(format!("navigator-{index}.queries"))
}

pub fn save_queries(path: &Path, log: &QueryLog) -> Result<(), String> {
    save(path, QUERIES_TAG, QUERIES_VERSION, log)
}

pub fn load_queries(path: &Path) -> Result<QueryLog, String> {
    load(path, QUERIES_TAG, QUERIES_VERSION)
}

fn save<T: Serialize>(path: &Path, tag: [u8; 4], version: u16, body: &T) -> Result<(), String> {
    let bytes = seal(tag, version, body).map_err(|e| format!("{}: {e}", path.display()))?;
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    write_atomic(path, &bytes).map_err(|e| format!("{}: {e}", path.display()))
}

fn load<T: DeserializeOwned>(path: &Path, tag: [u8; 4], version: u16) -> Result<T, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    unseal(tag, version, &bytes).map_err(|e| format!("{}: {e}", path.display()))
}

pub fn save_predator(path: &Path, ck: &PredatorCheckpoint) -> Result<(), String> {
    save(path, PREDATOR_TAG, PREDATOR_VERSION, ck)
}

/// Load a predator checkpoint; it must be predator `id`'s.
pub fn load_predator(path: &Path, id: usize) -> Result<PredatorCheckpoint, String> {
    let ck: PredatorCheckpoint = load(path, PREDATOR_TAG, PREDATOR_VERSION)?;
    if ck.id != id {
        return Err(format!(
            "{}: the checkpoint of predator {}, expected predator {id}",
            path.display(),
            ck.id
        ));
    }
    Ok(ck)
}

/// Predator `id` of the scenario, its checkpoints loaded when it is frozen (and the policy it
/// switches to, with `predator.switch_at`): the agent process's and the Python environment's.
pub fn predator(sc: &AgentScenario, id: usize) -> Result<Predator, String> {
    let frozen = sc.predator.policy == PredatorPolicy::Frozen;
    let load = |key: &str, dir: &str| -> Result<Option<crate::Falcon>, String> {
        if dir.is_empty() {
            return Err(format!("{key}: a frozen predator needs its checkpoint"));
        }
        Ok(Some(
            load_predator(&predator_path(Path::new(dir), id), id)?.falcon,
        ))
    };
    let now = if frozen {
        load("predator.checkpoints", &sc.predator.checkpoints)?
    } else {
        None
    };
    let next = if frozen && sc.predator.switch_at > 0 {
        load("predator.switch_to", &sc.predator.switch_to)?
    } else {
        None
    };
    Ok(Predator::new(id, sc.world.seed, &sc.predator, now, next))
}

/// Every predator's network from `dir` (the navigators' actual model).
pub fn load_predators(dir: &Path, predators: usize) -> Result<Vec<PredatorCheckpoint>, String> {
    (0..predators)
        .map(|k| load_predator(&predator_path(dir, k), k))
        .collect()
}

pub fn save_opponent_data(path: &Path, d: &OpponentData) -> Result<(), String> {
    save(path, OPPONENT_TAG, OPPONENT_VERSION, d)
}

/// Load opponent data of this version or of version 1 (read with `per_predator` empty). The
/// segments must add up to the instances.
pub fn load_opponent_data(path: &Path) -> Result<OpponentData, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let d = match unseal::<OpponentData>(OPPONENT_TAG, OPPONENT_VERSION, &bytes) {
        Err(FileError::Version { found: 1, .. }) => {
            let v1: OpponentDataV1 =
                unseal(OPPONENT_TAG, 1, &bytes).map_err(|e| format!("{}: {e}", path.display()))?;
            OpponentData {
                seed: v1.seed,
                missions: v1.missions,
                instances: v1.instances,
                per_predator: Vec::new(),
            }
        }
        r => r.map_err(|e| format!("{}: {e}", path.display()))?,
    };
    let sum = d
        .per_predator
        .iter()
        .try_fold(0u64, |s, n| s.checked_add(*n));
    if !d.per_predator.is_empty() && sum != Some(d.instances.len() as u64) {
        return Err(format!(
            "{}: the predators' segments hold {} instances, the file {}",
            path.display(),
            sum.map_or("more than 2^64".to_string(), |s| s.to_string()),
            d.instances.len()
        ));
    }
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::falcon::{Falcon, FalconParams};

    /// Opponent data of version 1 (before predators were told apart) still loads, with no
    /// segments; segments that do not add up are refused naming the file.
    #[test]
    fn opponent_data_of_version_1_loads_and_bad_segments_are_refused() {
        #[derive(Serialize)]
        struct V1 {
            seed: u64,
            missions: u64,
            instances: Vec<Instance>,
        }
        let dir = std::env::temp_dir().join(format!("memas-oppd-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let inst = |a: u8| Instance {
            state: vec![0.5; 4],
            action: a,
            q: 0.1,
        };
        let old = dir.join("v1.bin");
        let bytes = seal(
            OPPONENT_TAG,
            1,
            &V1 {
                seed: 3,
                missions: 2,
                instances: vec![inst(1), inst(2)],
            },
        )
        .unwrap();
        std::fs::write(&old, bytes).unwrap();
        let d = load_opponent_data(&old).unwrap();
        assert_eq!((d.seed, d.instances.len()), (3, 2));
        assert!(d.per_predator.is_empty() && d.by_predator().is_none());
        let new = dir.join("v2.bin");
        let mut d2 = OpponentData {
            per_predator: vec![1, 1],
            ..d
        };
        save_opponent_data(&new, &d2).unwrap();
        let back = load_opponent_data(&new).unwrap();
        assert_eq!(back.of_predator(1).unwrap()[0].action, 2);
        assert_eq!(back.segments(Opponents::Apart, 2, "D").unwrap().len(), 2);
        assert_eq!(
            back.segments(Opponents::Pooled, 2, "D").unwrap()[0].len(),
            2
        );
        let e = back.segments(Opponents::Apart, 3, "D").unwrap_err();
        assert!(e.contains("2 predators") && e.contains("has 3"), "{e}");
        d2.per_predator = vec![1, 5];
        save_opponent_data(&new, &d2).unwrap();
        let e = load_opponent_data(&new).unwrap_err();
        assert!(e.contains("v2.bin") && e.contains("segments"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_checkpoint_round_trips_and_a_damaged_one_names_its_file() {
        let dir = std::env::temp_dir().join(format!("memas-store-{}", std::process::id()));
        let ck = PredatorCheckpoint {
            id: 1,
            seed: 7,
            missions: 3,
            falcon: Falcon::new(38, FalconParams::default()),
        };
        let p = predator_path(&dir, 1);
        save_predator(&p, &ck).unwrap();
        assert_eq!(load_predator(&p, 1).unwrap(), ck);
        assert!(load_predator(&p, 0)
            .unwrap_err()
            .contains("expected predator 0"));
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
        let e = load_predator(&p, 1).unwrap_err();
        assert!(
            e.contains("predator-1.ckpt") && e.contains("truncated"),
            "{e}"
        );
        // opponent data is not a checkpoint
        let d = dir.join("d.bin");
        save_opponent_data(
            &d,
            &OpponentData {
                seed: 1,
                missions: 0,
                instances: vec![],
                per_predator: vec![],
            },
        )
        .unwrap();
        let e = load_predator(&d, 1).unwrap_err();
        assert!(e.contains("expected a PRED file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
