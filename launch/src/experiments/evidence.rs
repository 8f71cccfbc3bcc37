//! What the paper's claims read of a method's entry in an experiment's `summary.json`, as one
//! type for the writer and the reader: which runs its figures come from (each seed's digest,
//! which navigators) and Table 3's costs, per seed and per navigator. The experiments' writers
//! (`report.rs`, `classic.rs`) put these fields into each method's entry from this type, and
//! `claims/read.rs` reads them back through it, so a renamed field is a compile error, not a
//! claim that fails at run time. Every field defaults, for the summaries of older builds.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// A method's evidence (an entry of `methods`, or of the classic task's `learners`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub(crate) struct Evidence {
    /// Each seed's run digest, in the order of `seeds` (none for a method combined of others).
    #[serde(deserialize_with = "lenient")]
    pub digests: Vec<String>,
    /// The navigators the method reports (`None`: every one).
    #[serde(deserialize_with = "lenient")]
    pub navigators: Option<Vec<usize>>,
    #[serde(deserialize_with = "lenient")]
    pub seeds: Vec<u64>,
    /// Table 3's figures per seed (in the order of `seeds`), each navigator's (`null` for a
    /// method that predicted nothing).
    #[serde(deserialize_with = "lenient")]
    pub prediction_by_seed: Option<Costs<Vec<Vec<Figure>>>>,
    /// Table 3's figures, mean over seeds, each navigator's.
    #[serde(deserialize_with = "lenient")]
    pub prediction_per_navigator: Option<Costs<Vec<Figure>>>,
}

/// A field as its type, or its default where it is not of it: a damaged field of an older or
/// foreign summary costs that field, not the method's whole evidence.
fn lenient<'de, D, T>(d: D) -> Result<T, D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::de::DeserializeOwned + Default,
{
    let v = Value::deserialize(d)?;
    Ok(serde_json::from_value(v).unwrap_or_default())
}

/// A figure that may be missing: written as a number (`null` when it is no number), read
/// back as `None` when it is `null`.
pub(crate) type Figure = Option<f64>;

/// Table 3's costs: MT (candidate training s), PN (prediction events), PT (s in the
/// prediction loop), and the hit rate where it is kept.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub(crate) struct Costs<T> {
    pub mt_s: T,
    pub pn: T,
    pub pt_s: T,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hit_rate: Option<T>,
}

/// One of Table 3's costs, as a claim names it (`.mt`, `.pn`, `.pt`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Cost {
    Mt,
    Pn,
    Pt,
}

impl Cost {
    /// The cost a claim's suffix names.
    pub fn parse(s: &str) -> Option<Cost> {
        match s {
            "mt" => Some(Cost::Mt),
            "pn" => Some(Cost::Pn),
            "pt" => Some(Cost::Pt),
            _ => None,
        }
    }

    /// Its name in `summary.json`.
    pub fn field(self) -> &'static str {
        match self {
            Cost::Mt => "mt_s",
            Cost::Pn => "pn",
            Cost::Pt => "pt_s",
        }
    }

    pub fn of<T>(self, c: &Costs<T>) -> &T {
        match self {
            Cost::Mt => &c.mt_s,
            Cost::Pn => &c.pn,
            Cost::Pt => &c.pt_s,
        }
    }
}

impl Evidence {
    /// The evidence of a method's entry; a field not of its type (a foreign or damaged file)
    /// is read as missing.
    pub fn of(entry: &Value) -> Evidence {
        // from the borrowed entry: only the evidence's own fields are copied
        Evidence::deserialize(entry).unwrap_or_default()
    }

    /// Its fields put into a method's `entry` (an object).
    pub fn put_into(&self, entry: &mut Value) {
        if let (Value::Object(e), Ok(Value::Object(mine))) = (entry, serde_json::to_value(self)) {
            e.extend(mine);
        }
    }
}

/// Each figure of `v`, `None` where it is no number.
pub(crate) fn figures(v: &[f64]) -> Vec<Figure> {
    v.iter()
        .map(|&x| Some(x).filter(|x| x.is_finite()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each cost a claim names reads its own field, the one the writer names.
    #[test]
    fn each_cost_reads_its_own_field() {
        let c = Costs {
            mt_s: 1,
            pn: 2,
            pt_s: 3,
            hit_rate: None,
        };
        let written = serde_json::to_value(&c).unwrap();
        for (name, field, v) in [("mt", "mt_s", 1), ("pn", "pn", 2), ("pt", "pt_s", 3)] {
            let k = Cost::parse(name).unwrap();
            assert_eq!((*k.of(&c), k.field()), (v, field));
            assert_eq!(written[k.field()], v);
        }
        assert_eq!(Cost::parse("hit"), None);
    }

    /// What the writer puts is what the reader gets back, a number that is none (NaN) too.
    #[test]
    fn an_entry_reads_back_as_it_was_written() {
        let e = Evidence {
            digests: vec!["d1".into(), "d2".into()],
            navigators: Some(vec![0, 2]),
            seeds: vec![1, 2],
            prediction_by_seed: Some(Costs {
                mt_s: vec![figures(&[0.5, f64::NAN])],
                pn: vec![figures(&[3.0, 4.0])],
                pt_s: vec![figures(&[0.1, 0.2])],
                hit_rate: None,
            }),
            prediction_per_navigator: None,
        };
        let mut entry = serde_json::json!({"label": "M"});
        e.put_into(&mut entry);
        assert_eq!(entry["label"], "M");
        assert_eq!(entry["prediction_by_seed"]["mt_s"][0][1], Value::Null);
        assert!(entry["prediction_by_seed"].get("hit_rate").is_none());
        assert_eq!(Evidence::of(&entry), e);
        // an older entry: what it lacks defaults, and a field of another type is no evidence
        assert_eq!(
            Evidence::of(&serde_json::json!({"final": 1})),
            Evidence::default()
        );
        assert_eq!(
            Evidence::of(&serde_json::json!({"digests": 3})),
            Evidence::default()
        );
    }
}
