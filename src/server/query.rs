//! Query strings, parsed so that every refusal names its parameter: unknown, repeated or
//! ill-typed parameters are 422 problems with `field` set.

use super::problem::Problem;

const TITLE: &str = "invalid query";

pub struct Params(Vec<(String, String)>);

impl Params {
    /// Parses `raw` (the part after `?`) and refuses a parameter not in `known`.
    pub fn parse(raw: Option<&str>, known: &[&str]) -> Result<Params, Problem> {
        let pairs: Vec<(String, String)> =
            serde_urlencoded::from_str(raw.unwrap_or("")).map_err(|e| Problem::invalid(TITLE, ".", format!("query string: {e}")))?;
        for (i, (k, _)) in pairs.iter().enumerate() {
            if !known.contains(&k.as_str()) {
                return Err(Problem::invalid(TITLE, k, format!("unknown parameter {k:?}; known: {}", known.join(", "))));
            }
            if pairs[..i].iter().any(|(p, _)| p == k) {
                return Err(Problem::invalid(TITLE, k, format!("{k} given twice")));
            }
        }
        Ok(Params(pairs))
    }

    pub fn str(&self, name: &str) -> Option<&str> {
        self.0.iter().find(|(k, _)| k == name).map(|(_, v)| v.as_str())
    }

    pub fn int(&self, name: &str) -> Result<Option<i64>, Problem> {
        self.str(name).map(|v| v.parse::<i64>().map_err(|_| Problem::invalid(TITLE, name, format!("{name} must be an integer, got {v:?}")))).transpose()
    }

    pub fn bool(&self, name: &str) -> Result<Option<bool>, Problem> {
        self.str(name).map(|v| v.parse::<bool>().map_err(|_| Problem::invalid(TITLE, name, format!("{name} must be true or false, got {v:?}")))).transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(p: Problem) -> Option<String> {
        p.field_name().map(str::to_string)
    }

    #[test]
    fn each_refusal_names_its_parameter() {
        let p = Params::parse(Some("limit=abc&after_seq=3"), &["limit", "after_seq"]).unwrap();
        assert_eq!(p.int("after_seq").unwrap(), Some(3));
        assert_eq!(field(p.int("limit").unwrap_err()).as_deref(), Some("limit"));
        assert_eq!(field(Params::parse(Some("colour=red"), &["limit"]).err().unwrap()).as_deref(), Some("colour"));
        assert_eq!(field(Params::parse(Some("limit=1&limit=2"), &["limit"]).err().unwrap()).as_deref(), Some("limit"));
        assert_eq!(Params::parse(None, &["limit"]).unwrap().int("limit").unwrap(), None);
        assert_eq!(Params::parse(Some("history=yes"), &["history"]).unwrap().bool("history").unwrap_err().status().as_u16(), 422);
    }
}
