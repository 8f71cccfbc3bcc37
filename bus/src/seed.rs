//! A root seed is any u64 (`--seed 18446744073709551615` included), but a TOML integer is an
//! i64. In the scenario files a seed is an integer while it fits and a decimal string beyond;
//! both read back as the same u64. Use as `#[serde(with = "memas_bus::seed")]`.

use serde::{Deserialize, Deserializer, Serializer};

pub fn serialize<S: Serializer>(v: &u64, s: S) -> Result<S::Ok, S::Error> {
    match i64::try_from(*v) {
        Ok(i) => s.serialize_i64(i),
        Err(_) => s.serialize_str(&v.to_string()),
    }
}

pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Seed {
        Int(u64),
        Text(String),
    }
    match Seed::deserialize(d)? {
        Seed::Int(v) => Ok(v),
        Seed::Text(t) => t.trim().parse().map_err(|_| {
            serde::de::Error::custom(format!(
                "a seed is an integer from 0 to {}, not {t:?}",
                u64::MAX
            ))
        }),
    }
}

#[cfg(test)]
mod tests {
    #[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
    struct S {
        #[serde(with = "super")]
        seed: u64,
    }

    #[test]
    fn every_u64_goes_through_toml_and_back() {
        for seed in [0, 7, i64::MAX as u64, i64::MAX as u64 + 1, u64::MAX] {
            let text = toml::to_string(&S { seed }).unwrap();
            assert_eq!(toml::from_str::<S>(&text).unwrap(), S { seed }, "{text}");
        }
        assert_eq!(toml::to_string(&S { seed: 7 }).unwrap().trim(), "seed = 7");
        assert!(toml::from_str::<S>("seed = -1").is_err());
        assert!(toml::from_str::<S>("seed = \"x\"").is_err());
    }
}
