//! Every error the service returns: an RFC 9457 problem (`application/problem+json`) whose
//! `field` names the offending input, whether it came from the body, the path, the query
//! string or a header.

use crate::job::SpecError;
use crate::store::StoreError;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::json;

/// An RFC 9457 problem.
#[derive(Debug)]
pub struct Problem {
    status: StatusCode,
    title: &'static str,
    detail: String,
    field: Option<String>,
    /// extra headers a status needs (`WWW-Authenticate` on 401, `Allow` on 405)
    headers: Vec<(header::HeaderName, HeaderValue)>,
}

impl Problem {
    pub fn new(status: StatusCode, title: &'static str, detail: impl Into<String>) -> Self {
        Problem { status, title, detail: detail.into(), field: None, headers: Vec::new() }
    }

    pub fn field(mut self, f: &str) -> Self {
        self.field = Some(f.to_string());
        self
    }

    pub fn header(mut self, name: header::HeaderName, value: HeaderValue) -> Self {
        self.headers.push((name, value));
        self
    }

    /// 422 for one named input.
    pub fn invalid(title: &'static str, field: &str, detail: impl Into<String>) -> Self {
        Problem::new(StatusCode::UNPROCESSABLE_ENTITY, title, detail).field(field)
    }

    pub fn not_found(detail: impl Into<String>) -> Self {
        Problem::new(StatusCode::NOT_FOUND, "not found", detail)
    }

    pub fn internal(title: &'static str, detail: impl Into<String>) -> Self {
        Problem::new(StatusCode::INTERNAL_SERVER_ERROR, title, detail)
    }

    pub fn status(&self) -> StatusCode {
        self.status
    }

    pub fn detail(&self) -> &str {
        &self.detail
    }

    pub fn field_name(&self) -> Option<&str> {
        self.field.as_deref()
    }
}

impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        let mut body = json!({ "type": "about:blank", "title": self.title, "status": self.status.as_u16(), "detail": self.detail });
        if let Some(f) = self.field {
            body["field"] = json!(f);
        }
        let mut r = (self.status, body.to_string()).into_response();
        r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/problem+json"));
        for (k, v) in self.headers {
            r.headers_mut().insert(k, v);
        }
        r
    }
}

impl From<StoreError> for Problem {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NoSuchJob(id) => Problem::not_found(format!("no job {id}")),
            StoreError::NoSuchCampaign(id) => Problem::not_found(format!("no campaign {id}")),
            other => Problem::new(StatusCode::SERVICE_UNAVAILABLE, "storage error", other.to_string()),
        }
    }
}

/// A spec the parser or validator refused. A number too large for an f64 (`1e999`) is a
/// syntax error to serde_json, but the document is JSON: it is a bad field, not bad JSON.
pub fn spec_problem(e: SpecError) -> Problem {
    if e.syntax && !e.message.starts_with("number out of range") {
        Problem::new(StatusCode::BAD_REQUEST, "malformed JSON", e.to_string())
    } else {
        Problem::invalid("invalid job spec", &e.field, e.to_string())
    }
}

/// A serde_json error of a small request body (not a spec): 400 for bad JSON, 422 naming the
/// field otherwise.
pub fn body_problem(title: &'static str, e: serde_path_to_error::Error<serde_json::Error>) -> Problem {
    let path = e.path().to_string();
    let inner = e.into_inner();
    let syntax = matches!(inner.classify(), serde_json::error::Category::Syntax | serde_json::error::Category::Eof | serde_json::error::Category::Io);
    if syntax && !inner.to_string().starts_with("number out of range") {
        return Problem::new(StatusCode::BAD_REQUEST, "malformed JSON", inner.to_string());
    }
    let field = if path.is_empty() || path == "." { unknown_field(&inner.to_string()).unwrap_or_else(|| ".".into()) } else { path };
    Problem::invalid(title, &field, inner.to_string())
}

/// The field serde names in "unknown field `x`, expected ...".
fn unknown_field(message: &str) -> Option<String> {
    let rest = message.strip_prefix("unknown field `")?;
    Some(rest.split('`').next()?.to_string())
}

/// Routes that exist with other methods.
pub fn method_not_allowed(allow: &'static str) -> Problem {
    Problem::new(StatusCode::METHOD_NOT_ALLOWED, "method not allowed", format!("this resource answers {allow}"))
        .header(header::ALLOW, HeaderValue::from_static(allow))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_huge_number_is_a_bad_field_not_bad_json() {
        let e = SpecError { field: "beam.length_m".into(), message: "number out of range at line 1 column 9".into(), syntax: true };
        let p = spec_problem(e);
        assert_eq!(p.status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(p.field.as_deref(), Some("beam.length_m"));
        assert_eq!(unknown_field("unknown field `max_pointz`, expected one of"), Some("max_pointz".into()));
    }
}
