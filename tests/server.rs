//! The service end to end over loopback with a real SQLite file: in process (`serve` on
//! `127.0.0.1:0`, stopped through its shutdown future), and as the real `lienm` binary where a
//! process must die (kill -9, SIGTERM). Jobs are tiny clamped-clamped beams (4 elements, 32
//! steps per period) so that a branch of dozens of points takes about a second; the engine is
//! the real one.

use lienm::store::sqlite::SqliteStore as Store;
use serde_json::{Value, json};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Server {
    child: Child,
    base: String,
}

/// Where a running service answers.
trait Url {
    fn url(&self, path: &str) -> String;
}

impl Url for Server {
    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }
}

/// The service in this process: `serve` on 127.0.0.1:0, stopped by `stop`.
struct InProcess {
    base: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<Result<(), String>>,
}

impl Url for InProcess {
    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }
}

impl InProcess {
    async fn start(db: &str, workers: usize, max_attempts: i64, token: Option<&str>) -> InProcess {
        let cfg = lienm::server::Config {
            db: db.into(),
            bind: "127.0.0.1:0".into(),
            workers,
            token: token.map(str::to_string),
            max_attempts,
            max_db_pages: None,
            insecure: false,
            lease_ms: lienm::server::state::DEFAULT_LEASE_MS,
            job_threads: None,
        };
        let state = lienm::server::AppState::open(&cfg).await.unwrap();
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(lienm::server::serve(listener, state, workers, async {
            let _ = rx.await;
        }));
        InProcess { base, stop: Some(tx), task }
    }

    /// Asks for the planned stop and waits until `serve` has returned; how long that took.
    async fn shutdown(mut self) -> Duration {
        let t0 = Instant::now();
        let _ = self.stop.take().unwrap().send(());
        tokio::time::timeout(Duration::from_secs(30), &mut self.task).await.expect("serve did not return").unwrap().unwrap();
        t0.elapsed()
    }
}

impl Server {
    fn start(db: &str, extra: &[&str]) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_lienm"))
            .args(["serve", "--db", db, "--bind", "127.0.0.1:0"])
            .args(extra)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let base = line.trim().strip_prefix("lienm: listening on ").unwrap_or_else(|| panic!("unexpected first line {line:?}")).to_string();
        Server { child, base }
    }

    fn kill9(mut self) {
        self.child.kill().unwrap(); // SIGKILL
        self.child.wait().unwrap();
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn temp_db(tag: &str) -> String {
    let dir = std::env::temp_dir().join(format!("lienm-srv-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("lienm.db").to_string_lossy().into_owned()
}

fn tiny_spec(points: usize) -> Value {
    let mut spec: Value = serde_json::from_str(include_str!("../jobs/cc-nnm1-se2.json")).unwrap();
    spec["beam"]["elements"] = 4.into();
    spec["integration"]["steps_per_period"] = 32.into();
    spec["continuation"] = json!({ "max_points": points, "initial_step": 0.05, "max_step": 0.1 });
    spec
}

/// Checkpoints of a job as stored (bit-exact blobs).
async fn checkpoints(db: &str, job: &str) -> Vec<Vec<u8>> {
    let store = Store::open(db).await.unwrap();
    let c = store.checkpoints(job).await.unwrap();
    store.pool.close().await;
    c
}

/// The uninterrupted branch of `spec`, by `lienm run`.
async fn reference(spec: &Value, tag: &str) -> Vec<Vec<u8>> {
    let db = temp_db(tag);
    let mut child = Command::new(env!("CARGO_BIN_EXE_lienm"))
        .args(["run", "-", "--db", &db, "--json"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::io::Write::write_all(&mut child.stdin.take().unwrap(), spec.to_string().as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    checkpoints(&db, v["job_id"].as_str().unwrap()).await
}

async fn submit(c: &reqwest::Client, s: &impl Url, spec: &Value, key: Option<&str>) -> (u16, Value) {
    let mut r = c.post(s.url("/v1/jobs")).header("content-type", "application/json").body(spec.to_string());
    if let Some(k) = key {
        r = r.header("Idempotency-Key", k);
    }
    let resp = r.send().await.unwrap();
    let code = resp.status().as_u16();
    (code, resp.json().await.unwrap_or(Value::Null))
}

async fn job(c: &reqwest::Client, s: &impl Url, id: &str) -> Value {
    c.get(s.url(&format!("/v1/jobs/{id}"))).send().await.unwrap().json().await.unwrap()
}

async fn wait_for(c: &reqwest::Client, s: &impl Url, id: &str, what: impl Fn(&Value) -> bool, timeout: Duration) -> Value {
    let t0 = Instant::now();
    loop {
        let j = job(c, s, id).await;
        if what(&j) {
            return j;
        }
        assert!(t0.elapsed() < timeout, "timed out waiting on job {id}: {j}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn integrity_ok(db: &str) {
    let store = Store::open(db).await.unwrap();
    let row: (String,) = sqlx::query_as("PRAGMA integrity_check").fetch_one(&store.pool).await.unwrap();
    assert_eq!(row.0, "ok");
    store.pool.close().await;
}

async fn seqs(c: &reqwest::Client, s: &impl Url, id: &str) -> Vec<i64> {
    let v: Value = c.get(s.url(&format!("/v1/jobs/{id}/points"))).send().await.unwrap().json().await.unwrap();
    v["points"].as_array().unwrap().iter().map(|p| p["seq"].as_i64().unwrap()).collect()
}

/// kill -9 of the server at several pseudo-random moments of a branch, restarting each time:
/// the job is requeued on start-up, the final branch is bit-identical to an uninterrupted run,
/// seqs are contiguous with no duplicate, and the database passes `integrity_check`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_nine_at_random_moments_then_the_branch_is_bit_identical() {
    let spec = tiny_spec(400);
    let want = reference(&spec, "kill-ref").await;
    assert_eq!(want.len(), 400);
    let db = temp_db("kill");
    let c = reqwest::Client::new();
    let mut s = Server::start(&db, &["--max-attempts", "100"]);
    let (code, j) = submit(&c, &s, &spec, None).await;
    assert_eq!(code, 201, "{j}");
    let id = j["id"].as_str().unwrap().to_string();
    // deterministic "random" delays (LCG), 60..360 ms
    let mut x: u64 = 12345;
    let mut kills = 0;
    for _ in 0..6 {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        tokio::time::sleep(Duration::from_millis(60 + (x >> 33) % 300)).await;
        if job(&c, &s, &id).await["state"] == "succeeded" {
            break;
        }
        s.kill9();
        kills += 1;
        s = Server::start(&db, &["--max-attempts", "100"]);
    }
    let done = wait_for(&c, &s, &id, |j| j["state"] == "succeeded", Duration::from_secs(120)).await;
    assert_eq!(done["progress"]["points"], 400);
    assert!(kills >= 2, "the branch finished before the server could be killed twice");
    assert_eq!(seqs(&c, &s, &id).await, (0..400).collect::<Vec<_>>());
    drop(s);
    assert!(checkpoints(&db, &id).await == want, "resumed branch differs from the uninterrupted one");
    integrity_ok(&db).await;
}

/// Cancel while queued, while running, twice; resume after a cancel continues at the next seq
/// and ends with the uninterrupted branch.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_queued_running_twice_and_resume() {
    let db = temp_db("cancel");
    let c = reqwest::Client::new();
    let s = Server::start(&db, &["--workers", "1"]);
    let long = tiny_spec(60);
    let (_, a) = submit(&c, &s, &long, None).await;
    let a = a["id"].as_str().unwrap().to_string();
    let (_, b) = submit(&c, &s, &tiny_spec(5), None).await;
    let b = b["id"].as_str().unwrap().to_string();
    // B waits behind A on the single worker: cancel it while queued
    let r = c.post(s.url(&format!("/v1/jobs/{b}/cancel"))).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 202);
    assert_eq!(job(&c, &s, &b).await["state"], "cancelled");
    // A: cancel while running, twice
    wait_for(&c, &s, &a, |j| j["state"] == "running" && j["progress"]["points"].as_i64().unwrap() >= 3, Duration::from_secs(60)).await;
    for _ in 0..2 {
        let r = c.post(s.url(&format!("/v1/jobs/{a}/cancel"))).send().await.unwrap();
        assert_eq!(r.status().as_u16(), 202);
    }
    let j = wait_for(&c, &s, &a, |j| j["state"] == "cancelled", Duration::from_secs(30)).await;
    let stopped_at = j["progress"]["points"].as_i64().unwrap();
    assert!(stopped_at < 60, "cancel came too late");
    assert_eq!(c.post(s.url(&format!("/v1/jobs/{a}/cancel"))).send().await.unwrap().status().as_u16(), 202);
    // resume continues at the next seq
    let r = c.post(s.url(&format!("/v1/jobs/{a}/resume"))).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 202);
    wait_for(&c, &s, &a, |j| j["state"] == "succeeded", Duration::from_secs(60)).await;
    assert_eq!(seqs(&c, &s, &a).await, (0..60).collect::<Vec<_>>());
    // a finished job cannot be cancelled; resume may only raise limits
    assert_eq!(c.post(s.url(&format!("/v1/jobs/{a}/cancel"))).send().await.unwrap().status().as_u16(), 409);
    let r = c.post(s.url(&format!("/v1/jobs/{a}/resume"))).header("content-type", "application/json").body(r#"{"max_points": 10}"#).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 422);
    drop(s);
    let want = reference(&long, "cancel-ref").await;
    assert!(checkpoints(&db, &a).await == want);
}

/// 120 concurrent submissions from 4 clients: distinct keys give distinct jobs, the same key
/// and body the same job, the same key with another body 409.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_submissions_with_and_without_idempotency_keys() {
    let db = temp_db("idem");
    let s = Server::start(&db, &["--workers", "1"]);
    let base = s.base.clone();
    let mut tasks = Vec::new();
    for client in 0..4 {
        let base = base.clone();
        tasks.push(tokio::spawn(async move {
            let c = reqwest::Client::new();
            let srv = Server { child: Command::new("true").spawn().unwrap(), base };
            let mut out = Vec::new();
            for i in 0..30 {
                let (key, spec) = match i % 3 {
                    0 => (Some(format!("distinct-{client}-{i}")), tiny_spec(1)),
                    1 => (Some(format!("shared-{i}")), tiny_spec(1)),
                    _ => (None, tiny_spec(1)),
                };
                let (code, j) = submit(&c, &srv, &spec, key.as_deref()).await;
                out.push((key, code, j["id"].as_str().map(str::to_string)));
            }
            out
        }));
    }
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.unwrap());
    }
    assert_eq!(all.len(), 120);
    let mut ids = std::collections::HashMap::<String, String>::new();
    let mut distinct = std::collections::HashSet::new();
    for (key, code, id) in &all {
        assert!(*code == 201 || *code == 200, "{code}");
        let id = id.clone().unwrap();
        distinct.insert(id.clone());
        if let Some(k) = key
            && let Some(prev) = ids.insert(k.clone(), id.clone())
        {
            assert_eq!(prev, id, "key {k} gave two jobs");
        }
    }
    // 40 distinct-key + 10 shared keys + 40 keyless
    assert_eq!(distinct.len(), 40 + 10 + 40);
    let c = reqwest::Client::new();
    let (code, j) = submit(&c, &s, &tiny_spec(2), Some("shared-1")).await;
    assert_eq!(code, 409, "{j}");
    assert_eq!(j["field"], "Idempotency-Key");
}

/// Bad input never yields a 5xx or a queued job.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_matrix() {
    let db = temp_db("bad");
    let s = Server::start(&db, &[]);
    let c = reqwest::Client::new();
    let good = tiny_spec(1).to_string();
    let mut unknown = tiny_spec(1);
    unknown["beam"]["colour"] = "red".into();
    let mut range = tiny_spec(1);
    range["beam"]["elements"] = 0.into();
    let mut huge = tiny_spec(1);
    huge["beam"]["elements"] = 1_000_000.into();
    let big = format!("{{\"name\": \"{}\"}}", "x".repeat(300 * 1024));
    let with = |f: &dyn Fn(&mut Value)| {
        let mut v = tiny_spec(1);
        f(&mut v);
        v.to_string()
    };
    let rollup = include_str!("../jobs/static-rollup.json").to_string();
    let huge_number = good.replace("\"length_m\":1.0", "\"length_m\":1e999");
    assert!(huge_number.contains("1e999"));
    let cases: Vec<(&str, String, u16, Option<&str>)> = vec![
        ("application/json", with(&|v| v["nnm"]["mode"] = 150.into()), 422, Some("nnm.mode")),
        ("application/json", with(&|v| v["nnm"]["switch"] = json!({ "job": "nosuchjob", "seq": 0, "mode": 2 })), 422, Some("nnm.switch.job")),
        ("application/json", with(&|v| v["beam"]["length_m"] = json!(1e-320)), 422, Some("beam.length_m")),
        ("application/json", rollup, 422, Some("loads")),
        ("application/json", huge_number, 422, Some("beam.length_m")),
        ("application/json", "{ not json".into(), 400, None),
        ("application/json", format!("{good} xyz"), 400, None),
        ("application/json", format!("{good}{good}"), 400, None),
        ("application/json", "".into(), 400, None),
        ("application/json", unknown.to_string(), 422, Some("beam.colour")),
        ("application/json", range.to_string(), 422, Some("beam.elements")),
        ("application/json", huge.to_string(), 422, Some("beam.elements")),
        ("application/json", big, 413, None),
        ("text/plain", good.clone(), 415, None),
        ("application/x-www-form-urlencoded", good, 415, None),
    ];
    for (ct, body, want, field) in cases {
        let r = c.post(s.url("/v1/jobs")).header("content-type", ct).body(body).send().await.unwrap();
        let code = r.status().as_u16();
        let ctype = r.headers().get("content-type").map(|v| v.to_str().unwrap().to_string());
        let v: Value = r.json().await.unwrap();
        assert_eq!(code, want, "{ct}: {v}");
        assert_eq!(ctype.as_deref(), Some("application/problem+json"));
        if let Some(f) = field {
            assert_eq!(v["field"], f, "{v}");
        }
    }
    // campaigns: a bad axis or one refused combination is a 422 naming it, and queues nothing
    let campaign = |axes: Value| json!({ "name": "c", "base": tiny_spec(1), "axes": axes }).to_string();
    let campaigns: Vec<(String, u16, Option<&str>, &str)> = vec![
        (campaign(json!({ "mode": [1, 150], "elements": [4, 6] })), 422, Some("axes.mode"), "job 2 (mode=150 elements=4)"),
        (campaign(json!({ "elements": [4, 0] })), 422, Some("axes.elements"), "job 1 (elements=0)"),
        (campaign(json!({ "steps_per_period": [] })), 422, Some("axes.steps_per_period"), ""),
        (campaign(json!({ "colour": ["red"] })), 422, Some("axes.colour"), ""),
        (
            json!({ "name": "c", "base": with(&|v| v["beam"]["length_m"] = json!(-1.0)) .parse::<Value>().unwrap() }).to_string(),
            422,
            Some("base.beam.length_m"),
            "job 0 (base)",
        ),
        ("{ not json".into(), 400, None, ""),
    ];
    for (body, want, field, detail) in campaigns {
        let r = c.post(s.url("/v1/campaigns")).header("content-type", "application/json").body(body.clone()).send().await.unwrap();
        let code = r.status().as_u16();
        let v: Value = r.json().await.unwrap();
        assert_eq!(code, want, "{body}: {v}");
        if let Some(f) = field {
            assert_eq!(v["field"], f, "{v}");
        }
        assert!(v["detail"].as_str().unwrap().contains(detail), "{v}");
    }
    assert_eq!(c.get(s.url("/v1/campaigns/nope")).send().await.unwrap().status().as_u16(), 404);
    assert_eq!(c.get(s.url("/v1/campaigns/nope/results?format=xml")).send().await.unwrap().status().as_u16(), 422);
    let v: Value = c.get(s.url("/v1/jobs")).send().await.unwrap().json().await.unwrap();
    assert_eq!(v["jobs"].as_array().unwrap().len(), 0, "a bad submission queued a job");
    assert_eq!(c.get(s.url("/v1/jobs/nope")).send().await.unwrap().status().as_u16(), 404);
    assert_eq!(c.get(s.url("/v1/jobs?limit=0")).send().await.unwrap().status().as_u16(), 422);
    assert_eq!(c.get(s.url("/v1/jobs?state=sleeping")).send().await.unwrap().status().as_u16(), 422);
    assert_eq!(c.get(s.url("/v1/healthz")).send().await.unwrap().status().as_u16(), 200);
    // every refusal is a problem naming what is at fault
    let refusals: Vec<(reqwest::Method, &str, u16, Option<&str>)> = vec![
        (reqwest::Method::PUT, "/v1/jobs", 405, None),
        (reqwest::Method::PATCH, "/v1/jobs/x", 405, None),
        (reqwest::Method::DELETE, "/v1/jobs", 405, None),
        (reqwest::Method::DELETE, "/v1/jobs/x", 404, None),
        (reqwest::Method::GET, "/v1/jobs/x/spec", 404, None),
        (reqwest::Method::GET, "/v1/jobs?order=sideways", 422, Some("order")),
        (reqwest::Method::GET, "/v1/jobs/x/points?format=xml", 422, Some("format")),
        (reqwest::Method::GET, "/v1/jobs/x/cancel", 405, None),
        (reqwest::Method::GET, "/v1/jobs/x/points/abc", 422, Some("seq")),
        (reqwest::Method::GET, "/v1/jobs/x/points/-1", 422, Some("seq")),
        (reqwest::Method::GET, "/v1/jobs?limit=abc", 422, Some("limit")),
        (reqwest::Method::GET, "/v1/jobs?limit=0", 422, Some("limit")),
        (reqwest::Method::GET, "/v1/jobs?state=sleeping", 422, Some("state")),
        (reqwest::Method::GET, "/v1/jobs?colour=red", 422, Some("colour")),
        (reqwest::Method::GET, "/v1/jobs?cursor=1&cursor=2", 422, Some("cursor")),
        (reqwest::Method::GET, "/v1/jobs/x/points?after_seq=z", 422, Some("after_seq")),
        (reqwest::Method::GET, "/v1/jobs/x/points/0?history=maybe", 422, Some("history")),
        (reqwest::Method::GET, "/v1/jobs/x/plots/fep.svg?seq=q", 422, Some("seq")),
        (reqwest::Method::GET, "/v1/jobs/x/plots/colour.svg", 422, Some("kind")),
        (reqwest::Method::GET, "/v1/nowhere", 404, None),
    ];
    for (method, path, want, field) in refusals {
        let r = c.request(method.clone(), s.url(path)).send().await.unwrap();
        let code = r.status().as_u16();
        let ctype = r.headers().get("content-type").map(|v| v.to_str().unwrap().to_string());
        let allow = r.headers().get("allow").is_some();
        let v: Value = r.json().await.unwrap_or(Value::Null);
        assert_eq!(code, want, "{method} {path}: {v}");
        assert_eq!(ctype.as_deref(), Some("application/problem+json"), "{method} {path}");
        assert_eq!(v["status"], want, "{method} {path}: {v}");
        if want == 405 {
            assert!(allow, "{method} {path}: 405 without Allow");
        }
        if let Some(f) = field {
            assert_eq!(v["field"], f, "{method} {path}: {v}");
        }
    }
    let r = c.get(s.url("/v1/jobs/x/events")).header("Last-Event-ID", "abc").send().await.unwrap();
    assert_eq!(r.status().as_u16(), 422);
    // the generated OpenAPI document lists every route
    let doc: Value = c.get(s.url("/v1/openapi.json")).send().await.unwrap().json().await.unwrap();
    for path in [
        "/v1/jobs",
        "/v1/jobs/{id}",
        "/v1/jobs/{id}/cancel",
        "/v1/jobs/{id}/resume",
        "/v1/jobs/{id}/points",
        "/v1/jobs/{id}/points/{seq}",
        "/v1/jobs/{id}/events",
        "/v1/jobs/{id}/plots/{kind}.svg",
        "/v1/jobs/{id}/spec",
        "/v1/campaigns",
        "/v1/campaigns/{id}",
        "/v1/campaigns/{id}/results",
        "/v1/healthz",
    ] {
        assert!(doc["paths"].get(path).is_some(), "openapi.json lacks {path}");
    }
    // with the schemas of what goes in and comes out, and every error as a problem
    let schemas = &doc["components"]["schemas"];
    for name in [
        "JobSpec",
        "BeamSpec",
        "ContinuationSpec",
        "JobBody",
        "Progress",
        "PointRow",
        "ResumeBody",
        "ProblemBody",
        "JobsPage",
        "PointsPage",
        "CampaignSpec",
        "Axes",
        "Scene",
        "CampaignBody",
        "CampaignJobBody",
        "ResultsBody",
    ] {
        assert!(schemas.get(name).is_some(), "openapi.json lacks the schema {name}");
    }
    assert!(schemas["JobSpec"]["required"].as_array().unwrap().iter().any(|f| f == "beam"), "{}", schemas["JobSpec"]);
    let submit = &doc["paths"]["/v1/jobs"]["post"];
    assert!(submit["requestBody"]["content"]["application/json"]["schema"].to_string().contains("JobSpec"), "{submit}");
    assert!(submit["responses"]["201"]["content"]["application/json"]["schema"].to_string().contains("JobBody"), "{submit}");
    for code in ["200", "201", "400", "401", "409", "413", "415", "422"] {
        assert!(submit["responses"].get(code).is_some(), "POST /v1/jobs lacks status {code}");
    }
    let campaigns = &doc["paths"]["/v1/campaigns"]["post"];
    assert!(campaigns["requestBody"]["content"]["application/json"]["schema"].to_string().contains("CampaignSpec"), "{campaigns}");
    for code in ["200", "201", "400", "401", "409", "413", "415", "422"] {
        assert!(campaigns["responses"].get(code).is_some(), "POST /v1/campaigns lacks status {code}");
    }
    for (path, method) in [
        ("/v1/jobs/{id}", "get"),
        ("/v1/jobs/{id}/points", "get"),
        ("/v1/jobs/{id}/resume", "post"),
        ("/v1/jobs/{id}/events", "get"),
        ("/v1/campaigns/{id}", "get"),
        ("/v1/campaigns/{id}/results", "get"),
    ] {
        let r = &doc["paths"][path][method]["responses"];
        for code in ["401", "404"] {
            assert!(r[code]["content"]["application/problem+json"]["schema"].to_string().contains("ProblemBody"), "{method} {path} {code}: {r}");
        }
    }
}

/// Storage full (max_page_count): the job fails with a storage error and its points are
/// intact; after room is made, resume completes it. A database locked by another connection
/// makes the writer wait: nothing is lost or duplicated.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn storage_full_then_resume_and_a_locked_database() {
    let spec = tiny_spec(40);
    let want = reference(&spec, "full-ref").await;
    let db = temp_db("full");
    let c = reqwest::Client::new();
    {
        // the schema takes 16 pages (migrations/sqlite/0001..0004), the job and a few points the rest
        let s = Server::start(&db, &["--max-db-pages", "18"]);
        let (code, j) = submit(&c, &s, &spec, None).await;
        assert_eq!(code, 201, "{j}");
        let id = j["id"].as_str().unwrap().to_string();
        let j = wait_for(&c, &s, &id, |j| j["state"] == "failed" || j["state"] == "succeeded", Duration::from_secs(60)).await;
        assert_eq!(j["state"], "failed", "the quota was not reached: {j}");
        assert!(j["error"].as_str().unwrap().contains("storage full"), "{j}");
        let n = j["progress"]["points"].as_i64().unwrap();
        assert!(n > 0 && n < 40);
        assert_eq!(seqs(&c, &s, &id).await, (0..n).collect::<Vec<_>>());
        drop(s);
        // room made: restart without the quota, resume
        let s = Server::start(&db, &[]);
        assert_eq!(c.post(s.url(&format!("/v1/jobs/{id}/resume"))).send().await.unwrap().status().as_u16(), 202);
        // meanwhile another connection holds the write lock for 1.5 s
        let locker = Store::open(&db).await.unwrap();
        let mut tx = locker.pool.begin_with("BEGIN IMMEDIATE").await.unwrap();
        sqlx::query("UPDATE jobs SET updated_at = updated_at WHERE id = ?").bind(&id).execute(&mut *tx).await.unwrap();
        tokio::time::sleep(Duration::from_millis(1500)).await;
        tx.commit().await.unwrap();
        locker.pool.close().await;
        wait_for(&c, &s, &id, |j| j["state"] == "succeeded", Duration::from_secs(60)).await;
        assert_eq!(seqs(&c, &s, &id).await, (0..40).collect::<Vec<_>>());
        drop(s);
        assert!(checkpoints(&db, &id).await == want);
    }
    integrity_ok(&db).await;
}

/// With a bearer token the API refuses anonymous calls (healthz stays open); the event stream
/// replays a job's events and honours Last-Event-ID.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bearer_token_and_server_sent_events_with_last_event_id() {
    let db = temp_db("sse");
    let s = Server::start(&db, &["--token", "s3cret"]);
    let c = reqwest::Client::new();
    assert_eq!(c.get(s.url("/v1/healthz")).send().await.unwrap().status().as_u16(), 200);
    let r = c.post(s.url("/v1/jobs")).header("content-type", "application/json").body(tiny_spec(3).to_string()).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 401);
    assert_eq!(r.headers().get("www-authenticate").map(|v| v.to_str().unwrap()), Some("Bearer realm=\"lienm\""));
    assert_eq!(r.headers().get("content-type").map(|v| v.to_str().unwrap()), Some("application/problem+json"));
    let r = c.post(s.url("/v1/jobs")).header("content-type", "application/json").bearer_auth("wrong").body(tiny_spec(3).to_string()).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 401);
    let r = c.post(s.url("/v1/jobs")).header("content-type", "application/json").bearer_auth("s3cret").body(tiny_spec(3).to_string()).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let id = r.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    // the stream ends once the job has ended and every event was sent
    let body =
        c.get(s.url(&format!("/v1/jobs/{id}/events"))).bearer_auth("s3cret").timeout(Duration::from_secs(60)).send().await.unwrap().text().await.unwrap();
    let ids: Vec<i64> = body.lines().filter_map(|l| l.strip_prefix("id: ")).map(|v| v.parse().unwrap()).collect();
    let points = body.lines().filter(|l| *l == "event: point").count();
    assert_eq!(points, 3, "{body}");
    assert!(body.contains("\"state\":\"succeeded\""), "{body}");
    assert!(ids.windows(2).all(|w| w[0] < w[1]));
    // resume the stream after the second event: exactly the later ones come back
    let later = c
        .get(s.url(&format!("/v1/jobs/{id}/events")))
        .bearer_auth("s3cret")
        .header("Last-Event-ID", ids[1].to_string())
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let later_ids: Vec<i64> = later.lines().filter_map(|l| l.strip_prefix("id: ")).map(|v| v.parse().unwrap()).collect();
    assert_eq!(later_ids, ids[2..].to_vec());
}

/// A job submitted with `nnm.switch` starts from a point of a job the service stored before
/// (README "Tracing a narrow tongue"): its first orbit is its own point 0, and the branch goes
/// on as any other. A switch whose corrector does not converge (onto NNM3 here) fails that job
/// with the reason; one from a job that does not exist is refused at the door.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_submitted_job_can_start_by_branch_switching() {
    let db = temp_db("switch");
    let c = reqwest::Client::new();
    let s = Server::start(&db, &["--workers", "1"]);
    let (_, a) = submit(&c, &s, &tiny_spec(6), None).await;
    let a = a["id"].as_str().unwrap().to_string();
    wait_for(&c, &s, &a, |j| j["state"] == "succeeded", Duration::from_secs(60)).await;
    let switching = |from: &str, mode: usize| {
        let mut spec = tiny_spec(3);
        spec["nnm"]["switch"] = json!({ "job": from, "seq": 5, "mode": mode, "amplitude_m": 1e-6 });
        spec
    };
    let ended = |j: &Value| j["state"] == "succeeded" || j["state"] == "failed";
    let (code, b) = submit(&c, &s, &switching(&a, 4), None).await;
    assert_eq!(code, 201, "{b}");
    let b = b["id"].as_str().unwrap().to_string();
    let j = wait_for(&c, &s, &b, ended, Duration::from_secs(60)).await;
    assert_eq!(j["state"], "succeeded", "{j}");
    assert_eq!(seqs(&c, &s, &b).await, [0, 1, 2]);
    let (code, v) = submit(&c, &s, &switching("nosuchjob", 4), None).await;
    assert_eq!((code, v["field"].as_str()), (422, Some("nnm.switch.job")), "{v}");
    for (spec, why) in [(switching(&a, 3), "did not converge")] {
        let (_, bad) = submit(&c, &s, &spec, None).await;
        let bad = bad["id"].as_str().unwrap().to_string();
        let j = wait_for(&c, &s, &bad, ended, Duration::from_secs(60)).await;
        assert_eq!(j["state"], "failed", "{j}");
        assert!(j["error"].as_str().is_some_and(|e| e.contains(why)), "{j}");
        assert!(seqs(&c, &s, &bad).await.is_empty());
    }
    drop(s);
    integrity_ok(&db).await;
}

/// Opens an event stream and collects it in the background until it ends.
async fn stream(c: &reqwest::Client, s: &impl Url, id: &str) -> tokio::task::JoinHandle<String> {
    let resp = c.get(s.url(&format!("/v1/jobs/{id}/events"))).send().await.unwrap();
    assert_eq!(resp.status().as_u16(), 200);
    tokio::spawn(async move { resp.text().await.unwrap_or_default() })
}

/// A planned stop with three event streams open: `serve` returns within 2 s, each stream gets
/// the job's `interrupted` state and then a final `shutdown` event, and the job resumes at the
/// next start.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_with_open_event_streams_is_prompt_and_streams_get_a_final_event() {
    let db = temp_db("term");
    let c = reqwest::Client::new();
    let s = InProcess::start(&db, 1, 3, None).await;
    let (code, j) = submit(&c, &s, &tiny_spec(100_000), None).await;
    assert_eq!(code, 201, "{j}");
    let id = j["id"].as_str().unwrap().to_string();
    wait_for(&c, &s, &id, |j| j["progress"]["points"].as_i64().unwrap() >= 2, Duration::from_secs(60)).await;
    let mut streams = Vec::new();
    for _ in 0..3 {
        streams.push(stream(&c, &s, &id).await);
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let took = s.shutdown().await;
    assert!(took < Duration::from_secs(2), "shutdown took {took:?}");
    for h in streams {
        let body = tokio::time::timeout(Duration::from_secs(2), h).await.expect("stream still open").unwrap();
        assert!(
            body.trim_end().ends_with("\"reason\":\"the server is shutting down; reconnect with Last-Event-ID\"}"),
            "{}",
            &body[body.len().saturating_sub(300)..]
        );
        assert!(body.contains("event: shutdown"));
        assert!(body.contains("\"state\":\"interrupted\""), "{}", &body[body.len().saturating_sub(300)..]);
    }
    let s = InProcess::start(&db, 1, 3, None).await;
    let j = wait_for(&c, &s, &id, |j| j["state"] == "running", Duration::from_secs(30)).await;
    assert_eq!(j["attempts"], 1, "a planned stop spent an attempt: {j}");
    s.shutdown().await;
}

/// The same through the binary: SIGTERM with three streams open ends the process within 2 s.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_with_open_event_streams_exits_promptly() {
    let db = temp_db("sigterm");
    let c = reqwest::Client::new();
    let mut s = Server::start(&db, &[]);
    let (_, j) = submit(&c, &s, &tiny_spec(100_000), None).await;
    let id = j["id"].as_str().unwrap().to_string();
    wait_for(&c, &s, &id, |j| j["progress"]["points"].as_i64().unwrap() >= 2, Duration::from_secs(60)).await;
    let mut streams = Vec::new();
    for _ in 0..3 {
        streams.push(stream(&c, &s, &id).await);
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let t0 = Instant::now();
    assert!(Command::new("kill").args(["-TERM", &s.child.id().to_string()]).status().unwrap().success());
    let status = loop {
        if let Some(st) = s.child.try_wait().unwrap() {
            break st;
        }
        assert!(t0.elapsed() < Duration::from_secs(2), "still running 2 s after SIGTERM");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert!(status.success(), "{status:?}");
    for h in streams {
        let body = tokio::time::timeout(Duration::from_secs(2), h).await.unwrap().unwrap();
        assert!(body.contains("event: shutdown"), "{}", &body[body.len().saturating_sub(300)..]);
    }
}

/// Five planned restarts with `--max-attempts 1`: none spends the budget, and the branch is
/// bit-identical to an uninterrupted run. A crash with the budget spent fails the job, with a
/// `failed` event on its stream.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn planned_restarts_spend_no_attempt_and_keep_the_branch_bit_identical() {
    let spec = tiny_spec(300);
    let want = reference(&spec, "restart-ref").await;
    let db = temp_db("restart");
    let c = reqwest::Client::new();
    let s = InProcess::start(&db, 1, 1, None).await;
    let (_, j) = submit(&c, &s, &spec, None).await;
    let id = j["id"].as_str().unwrap().to_string();
    let mut s = Some(s);
    let mut stops = 0;
    for round in 0..5 {
        let srv = s.take().unwrap();
        let seen = job(&c, &srv, &id).await["progress"]["points"].as_i64().unwrap();
        let j = wait_for(&c, &srv, &id, |j| j["state"] == "succeeded" || j["progress"]["points"].as_i64().unwrap() > seen + 2, Duration::from_secs(60)).await;
        if j["state"] == "succeeded" {
            s = Some(srv);
            break;
        }
        srv.shutdown().await;
        stops += 1;
        let srv = InProcess::start(&db, 1, 1, None).await;
        let j = job(&c, &srv, &id).await;
        assert_ne!(j["state"], "failed", "round {round}: {j}");
        s = Some(srv);
    }
    let s = s.unwrap();
    let done = wait_for(&c, &s, &id, |j| j["state"] == "succeeded" || j["state"] == "failed", Duration::from_secs(120)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(stops, 5, "the branch finished after {stops} planned stops");
    assert_eq!(seqs(&c, &s, &id).await, (0..300).collect::<Vec<_>>());
    s.shutdown().await;
    assert!(checkpoints(&db, &id).await == want, "restarted branch differs from the uninterrupted one");
    // one crash with --max-attempts 1 spends the budget
    let srv = Server::start(&db, &["--max-attempts", "1"]);
    let (_, j) = submit(&c, &srv, &tiny_spec(100_000), None).await;
    let id = j["id"].as_str().unwrap().to_string();
    wait_for(&c, &srv, &id, |j| j["state"] == "running", Duration::from_secs(60)).await;
    srv.kill9();
    let srv = Server::start(&db, &["--max-attempts", "1"]);
    let j = job(&c, &srv, &id).await;
    assert_eq!(j["state"], "failed", "{j}");
    assert!(j["error"].as_str().unwrap().contains("attempt budget"), "{j}");
    let body = c.get(srv.url(&format!("/v1/jobs/{id}/events"))).timeout(Duration::from_secs(10)).send().await.unwrap().text().await.unwrap();
    let last = body.split("\n\n").filter(|e| e.contains("event: ")).last().unwrap_or("");
    assert!(last.contains("\"state\":\"failed\"") && last.contains("attempt budget"), "{body}");
    integrity_ok(&db).await;
}

/// A raw HTTP/1.1 request with a chunked body; the status and the body of the answer.
async fn chunked(base: &str, path: &str, body: &str) -> (u16, String) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let addr = base.strip_prefix("http://").unwrap();
    let mut sock = tokio::net::TcpStream::connect(addr).await.unwrap();
    let req = format!(
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n{:x}\r\n{body}\r\n0\r\n\r\n",
        body.len()
    );
    sock.write_all(req.as_bytes()).await.unwrap();
    let mut out = String::new();
    sock.read_to_string(&mut out).await.unwrap();
    let code = out.split_whitespace().nth(1).unwrap().parse().unwrap();
    (code, out)
}

/// A resume body sent chunked is read like any other: a shrinking limit is refused, a raise is
/// honoured; trailing bytes after a resume body are refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_chunked_resume_body_is_honoured() {
    let db = temp_db("chunked");
    let c = reqwest::Client::new();
    let s = InProcess::start(&db, 1, 3, None).await;
    let (_, j) = submit(&c, &s, &tiny_spec(4), None).await;
    let id = j["id"].as_str().unwrap().to_string();
    wait_for(&c, &s, &id, |j| j["state"] == "succeeded", Duration::from_secs(60)).await;
    let path = format!("/v1/jobs/{id}/resume");
    let (code, out) = chunked(&s.base, &path, r#"{"max_points": 2}"#).await;
    assert_eq!(code, 422, "{out}");
    assert!(out.contains("\"field\":\"max_points\""), "{out}");
    let r = c.post(s.url(&path)).header("content-type", "application/json").body(r#"{"max_points": 6} xyz"#).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 400);
    let (code, out) = chunked(&s.base, &path, r#"{"max_points": 6}"#).await;
    assert_eq!(code, 202, "{out}");
    let j = wait_for(&c, &s, &id, |j| j["state"] == "succeeded", Duration::from_secs(60)).await;
    assert_eq!(j["progress"]["points"], 6, "{j}");
    assert_eq!(j["progress"]["max_points"], 6, "{j}");
    s.shutdown().await;
}

/// An Idempotency-Key is any UTF-8 text, and it is tied to the spec as parsed: the same spec
/// with other whitespace and field order is the same job; a key that is not UTF-8 is refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idempotency_keys_are_utf8_and_tied_to_the_spec() {
    let db = temp_db("utf8key");
    let c = reqwest::Client::new();
    let s = InProcess::start(&db, 1, 3, None).await;
    let spec = tiny_spec(1);
    let post = |body: String, key: &'static [u8]| {
        c.post(s.url("/v1/jobs"))
            .header("content-type", "application/json")
            .header("Idempotency-Key", reqwest::header::HeaderValue::from_bytes(key).unwrap())
            .body(body)
            .send()
    };
    let key = "schlüssel-λ-1".as_bytes();
    let r = post(spec.to_string(), key).await.unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let first: Value = r.json().await.unwrap();
    let r = post(serde_json::to_string_pretty(&spec).unwrap(), key).await.unwrap();
    assert_eq!(r.status().as_u16(), 200, "whitespace made another spec");
    let again: Value = r.json().await.unwrap();
    assert_eq!(again["id"], first["id"]);
    let r = post(tiny_spec(2).to_string(), key).await.unwrap();
    assert_eq!(r.status().as_u16(), 409);
    let r = post(spec.to_string(), b"\xff\xfe").await.unwrap();
    assert_eq!(r.status().as_u16(), 422);
    assert_eq!(r.json::<Value>().await.unwrap()["field"], "Idempotency-Key");
    s.shutdown().await;
}

/// Checks at the door: a spec that cannot run is refused with 422 naming the field, not queued
/// to fail later; a resumed job no longer shows how it stopped before.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn specs_that_cannot_run_are_refused_at_the_door() {
    let db = temp_db("door");
    let c = reqwest::Client::new();
    let s = InProcess::start(&db, 1, 3, None).await;
    let (_, a) = submit(&c, &s, &tiny_spec(3), None).await;
    let a = a["id"].as_str().unwrap().to_string();
    wait_for(&c, &s, &a, |j| j["state"] == "succeeded", Duration::from_secs(60)).await;
    let with = |f: &dyn Fn(&mut Value)| {
        let mut v = tiny_spec(3);
        f(&mut v);
        v
    };
    let mut other_beam = tiny_spec(3);
    other_beam["beam"]["elements"] = 5.into();
    let rollup: Value = serde_json::from_str(include_str!("../jobs/static-rollup.json")).unwrap();
    let cases: Vec<(Value, &str)> = vec![
        (with(&|v| v["nnm"]["mode"] = 150.into()), "nnm.mode"),
        (with(&|v| v["nnm"]["switch"] = json!({ "job": "nosuchjob", "seq": 0, "mode": 2 })), "nnm.switch.job"),
        (with(&|v| v["nnm"]["switch"] = json!({ "job": a, "seq": 99, "mode": 2 })), "nnm.switch.seq"),
        (with(&|v| v["nnm"]["switch"] = json!({ "job": a, "seq": 1, "mode": 150 })), "nnm.switch.mode"),
        (
            {
                let mut v = other_beam.clone();
                v["nnm"]["switch"] = json!({ "job": a, "seq": 1, "mode": 2 });
                v
            },
            "nnm.switch.job",
        ),
        (with(&|v| v["beam"]["length_m"] = json!(1e-320)), "beam.length_m"),
        (with(&|v| v["beam"]["section"]["thickness_m"] = json!(1e-310)), "beam.section.thickness_m"),
        (rollup, "loads"),
        // a whirl on a beam without an axial symmetry, a partner that is not a mode, a partner
        // without the phase condition a moving start needs
        (with(&|v| v["integration"] = json!({ "steps_per_period": 64, "phase_condition": "poincare", "whirl": true })), "integration.whirl"),
        (with(&|v| v["integration"] = json!({ "steps_per_period": 66, "phase_condition": "poincare", "whirl": true })), "integration.whirl"),
        (
            with(&|v| {
                v["integration"] = json!({ "phase_condition": "poincare" });
                v["nnm"]["partner_mode"] = 150.into();
            }),
            "nnm.partner_mode",
        ),
        (with(&|v| v["nnm"]["partner_mode"] = 2.into()), "nnm.partner_mode"),
    ];
    for (spec, field) in cases {
        let (code, v) = submit(&c, &s, &spec, None).await;
        assert_eq!(code, 422, "{field}: {v}");
        assert_eq!(v["field"], field, "{v}");
    }
    // a huge number is a bad field, not malformed JSON
    let text = tiny_spec(3).to_string().replace("\"length_m\":1.0", "\"length_m\":1e999");
    assert!(text.contains("1e999"));
    let r = c.post(s.url("/v1/jobs")).header("content-type", "application/json").body(text).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 422);
    assert_eq!(r.json::<Value>().await.unwrap()["field"], "beam.length_m");
    // plots name the parameter at fault
    let r = c.get(s.url(&format!("/v1/jobs/{a}/plots/history.svg?seq=99"))).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 422);
    assert_eq!(r.json::<Value>().await.unwrap()["field"], "seq");
    // cancelled, then resumed: the old stop reason is gone
    let (_, b) = submit(&c, &s, &tiny_spec(100_000), None).await;
    let b = b["id"].as_str().unwrap().to_string();
    wait_for(&c, &s, &b, |j| j["state"] == "running", Duration::from_secs(60)).await;
    c.post(s.url(&format!("/v1/jobs/{b}/cancel"))).send().await.unwrap();
    let j = wait_for(&c, &s, &b, |j| j["state"] == "cancelled", Duration::from_secs(60)).await;
    assert_eq!(j["stop_reason"], "cancelled");
    let r: Value = c.post(s.url(&format!("/v1/jobs/{b}/resume"))).send().await.unwrap().json().await.unwrap();
    assert_eq!(r["state"], "queued", "{r}");
    assert_eq!(r["stop_reason"], Value::Null, "{r}");
    c.post(s.url(&format!("/v1/jobs/{b}/cancel"))).send().await.unwrap();
    s.shutdown().await;
}

/// A job's progress says where the branch is, how close each stopping limit is, how fast it
/// goes and when it should stop; the event of the newest point carries the same.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn progress_names_the_latest_point_each_limit_the_rate_and_the_expected_stop() {
    let db = temp_db("progress");
    let c = reqwest::Client::new();
    let s = InProcess::start(&db, 1, 3, None).await;
    let mut spec = tiny_spec(30);
    spec["continuation"]["max_probe_amplitude"] = json!(50.0);
    let (_, j) = submit(&c, &s, &spec, None).await;
    let id = j["id"].as_str().unwrap().to_string();
    let mut events = stream(&c, &s, &id).await;
    let j = wait_for(&c, &s, &id, |j| j["progress"]["points"].as_i64().unwrap() >= 10, Duration::from_secs(60)).await;
    let p = &j["progress"];
    assert!(p["latest"]["frequency_hz"].as_f64().unwrap() > 0.0, "{p}");
    assert!(p["latest"]["probe_amplitude"].as_f64().unwrap() > 0.0, "{p}");
    assert!(p["points_per_minute"].as_f64().unwrap() > 0.0, "{p}");
    let names: Vec<&str> = p["limits"].as_array().unwrap().iter().map(|l| l["limit"].as_str().unwrap()).collect();
    assert_eq!(names, ["max_points", "max_probe_amplitude"], "{p}");
    assert!(p["expected_stop"]["eta_s"].as_f64().is_some(), "{p}");
    let j = wait_for(&c, &s, &id, |j| j["state"] == "succeeded", Duration::from_secs(60)).await;
    let p = &j["progress"];
    assert_eq!(p["latest"]["seq"], 29, "{p}");
    assert_eq!(p["limits"][0]["fraction"], 1.0, "{p}");
    let body = tokio::time::timeout(Duration::from_secs(10), &mut events).await.unwrap().unwrap();
    let last_point = body.split("\n\n").filter(|e| e.contains("event: point")).last().unwrap();
    assert!(last_point.contains("\"progress\"") && last_point.contains("\"probe_amplitude\""), "{last_point}");
    // stability too, so that a live plot can draw stable and unstable points apart
    assert!(body.split("\n\n").filter(|e| e.contains("event: point")).all(|e| e.contains("\"stable\":")), "{body}");
    s.shutdown().await;
}

/// A job says which model its run chose (`model.kind = "auto"` resolved) and why: null while
/// no worker has started it, then the run's choice, in the job and in the listing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_says_which_model_its_run_chose() {
    let db = temp_db("model");
    let c = reqwest::Client::new();
    let mut spec = tiny_spec(3);
    spec["model"]["kind"] = json!("auto");
    let s = InProcess::start(&db, 0, 3, None).await;
    let (status, j) = submit(&c, &s, &spec, None).await;
    assert_eq!(status, 201, "{j}");
    assert_eq!(j["model"], Value::Null, "{j}");
    let id = j["id"].as_str().unwrap().to_string();
    s.shutdown().await;
    let s = InProcess::start(&db, 1, 3, None).await;
    let j = wait_for(&c, &s, &id, |j| j["state"] == "succeeded", Duration::from_secs(60)).await;
    assert_eq!(j["model"]["chosen"], "se2", "{j}");
    let reason = j["model"]["reason"].as_str().unwrap();
    assert!(reason.starts_with("planar: the section gives in-plane bending only"), "{reason}");
    let list: Value = c.get(s.url("/v1/jobs")).send().await.unwrap().json().await.unwrap();
    assert_eq!(list["jobs"][0]["model"], j["model"], "{list}");
    // the stored spec keeps `auto`: the choice is the run's, made again on every run
    let stored: Value = c.get(s.url(&format!("/v1/jobs/{id}/spec"))).send().await.unwrap().json().await.unwrap();
    assert_eq!(stored["model"]["kind"], "auto", "{stored}");
    s.shutdown().await;
}

/// The API surface around a job: its stored spec, newest-first listing, whole-branch exports
/// by `?format=`, and DELETE of an ended job with its points.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn spec_listing_exports_and_delete() {
    let db = temp_db("surface");
    let c = reqwest::Client::new();
    let s = InProcess::start(&db, 1, 3, None).await;
    let (_, a) = submit(&c, &s, &tiny_spec(1200), None).await;
    let a = a["id"].as_str().unwrap().to_string();
    let (_, b) = submit(&c, &s, &tiny_spec(2), None).await;
    let b = b["id"].as_str().unwrap().to_string();
    let spec: Value = c.get(s.url(&format!("/v1/jobs/{a}/spec"))).send().await.unwrap().json().await.unwrap();
    assert_eq!(spec["continuation"]["max_points"], 1200);
    assert_eq!(spec["integration"]["rho_inf"], 1.0, "defaults are filled in: {spec}");
    let ids = |v: Value| v["jobs"].as_array().unwrap().iter().map(|j| j["id"].as_str().unwrap().to_string()).collect::<Vec<_>>();
    assert_eq!(ids(c.get(s.url("/v1/jobs")).send().await.unwrap().json().await.unwrap()), [b.as_str(), a.as_str()]);
    assert_eq!(ids(c.get(s.url("/v1/jobs?order=oldest")).send().await.unwrap().json().await.unwrap()), [a.as_str(), b.as_str()]);
    let page: Value = c.get(s.url("/v1/jobs?limit=1")).send().await.unwrap().json().await.unwrap();
    let next = page["next_cursor"].as_i64().unwrap();
    assert_eq!(ids(c.get(s.url(&format!("/v1/jobs?limit=1&cursor={next}"))).send().await.unwrap().json().await.unwrap()), [a.as_str()]);
    // a running job cannot be deleted
    wait_for(&c, &s, &a, |j| j["state"] == "running", Duration::from_secs(60)).await;
    assert_eq!(c.delete(s.url(&format!("/v1/jobs/{a}"))).send().await.unwrap().status().as_u16(), 409);
    let done = wait_for(&c, &s, &a, |j| j["state"] == "succeeded", Duration::from_secs(120)).await;
    // the tiny branch ends by itself a little before 1200 points
    let n = done["progress"]["points"].as_i64().unwrap() as usize;
    assert!(n > 1000, "{done}");
    // exports are the whole branch, past the 1000 points of a JSON page
    let csv = c.get(s.url(&format!("/v1/jobs/{a}/points?format=csv"))).send().await.unwrap().text().await.unwrap();
    assert_eq!(csv.lines().count(), 1 + n);
    assert!(csv.starts_with("seq,") && csv.lines().nth(1).unwrap().starts_with("0,"));
    assert!(csv.lines().last().unwrap().starts_with(&format!("{},", n - 1)));
    let nd = c.get(s.url(&format!("/v1/jobs/{a}/points?format=ndjson&after_seq=99"))).header("accept", "text/csv").send().await.unwrap().text().await.unwrap();
    assert_eq!(nd.lines().count(), n - 100);
    let page = c.get(s.url(&format!("/v1/jobs/{a}/points?format=csv&limit=5"))).send().await.unwrap().text().await.unwrap();
    assert_eq!(page.lines().count(), 6);
    let json: Value = c.get(s.url(&format!("/v1/jobs/{a}/points"))).send().await.unwrap().json().await.unwrap();
    assert_eq!(json["points"].as_array().unwrap().len(), 1000);
    assert_eq!(json["next_after_seq"], 999);
    // delete: the job, its points and its events go
    assert_eq!(c.delete(s.url(&format!("/v1/jobs/{a}"))).send().await.unwrap().status().as_u16(), 204);
    assert_eq!(c.get(s.url(&format!("/v1/jobs/{a}"))).send().await.unwrap().status().as_u16(), 404);
    assert_eq!(c.delete(s.url(&format!("/v1/jobs/{a}"))).send().await.unwrap().status().as_u16(), 404);
    s.shutdown().await;
    assert!(checkpoints(&db, &a).await.is_empty());
    let store = Store::open(&db).await.unwrap();
    let left: (i64,) = sqlx::query_as("SELECT COUNT(*) FROM events WHERE job_id = ?").bind(&a).fetch_one(&store.pool).await.unwrap();
    assert_eq!(left.0, 0);
    store.pool.close().await;
    integrity_ok(&db).await;
}

/// The local assets an HTML page names in `src="/..."` and `href="/..."`.
fn assets_named(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for attr in ["src=\"/", "href=\"/"] {
        let mut rest = html;
        while let Some(i) = rest.find(attr) {
            rest = &rest[i + attr.len() - 1..];
            let end = rest.find('"').unwrap();
            out.push(rest[..end].to_string());
            rest = &rest[end..];
        }
    }
    out
}

/// The page at `/` and the assets it names are served with their content types and need no
/// token even when the API does; its script uses the API routes it shows.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_and_its_assets_are_served_without_a_token() {
    let db = temp_db("page");
    let c = reqwest::Client::new();
    let s = InProcess::start(&db, 1, 3, Some("s3cret")).await;
    assert_eq!(c.get(s.url("/v1/jobs")).send().await.unwrap().status().as_u16(), 401);
    let r = c.get(s.url("/")).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let ct = |r: &reqwest::Response| r.headers().get("content-type").map(|v| v.to_str().unwrap().to_string()).unwrap_or_default();
    assert!(ct(&r).starts_with("text/html"), "{}", ct(&r));
    assert!(r.headers().get("content-security-policy").is_some_and(|v| v.to_str().unwrap().starts_with("default-src 'self'")));
    let html = r.text().await.unwrap();
    let assets = assets_named(&html);
    assert!(assets.iter().any(|a| a.ends_with(".js")) && assets.iter().any(|a| a.ends_with(".css")), "{assets:?}");
    let mut script = String::new();
    for a in &assets {
        let r = c.get(s.url(a)).send().await.unwrap();
        assert_eq!(r.status().as_u16(), 200, "{a}");
        let want = if a.ends_with(".js") { "text/javascript" } else { "text/css" };
        assert!(ct(&r).starts_with(want), "{a}: {}", ct(&r));
        if a.ends_with(".js") {
            script.push_str(&r.text().await.unwrap());
        }
    }
    let routes = ["/v1/jobs?limit=", "\"/v1/jobs/\" + id", "/events", "/points?format=ndjson", "/plots/", "/points?format=", "/spec"];
    for route in routes.into_iter().chain(["Last-Event-ID", "Authorization"]) {
        assert!(script.contains(route), "the script does not use {route}");
    }
    for kind in lienm::plot::KINDS {
        assert!(html.contains(&format!("data-plot=\"{kind}\"")), "no link to the {kind} plot");
    }
    assert_eq!(c.get(s.url("/nothing.js")).send().await.unwrap().status().as_u16(), 404);
    s.shutdown().await;
}

/// A campaign over HTTP: submitted twice with one Idempotency-Key (one campaign), run by the
/// service's worker, its status aggregated from its jobs', its results one CSV and one JSON
/// table whose rows are the jobs' own last points.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_campaign_runs_and_exports_one_table() {
    let db = temp_db("campaign");
    let c = reqwest::Client::new();
    let s = InProcess::start(&db, 1, 3, None).await;
    let body = json!({ "name": "modes x meshes", "base": tiny_spec(3), "axes": { "mode": [1, 2], "elements": [4, 6] } });
    let post = || c.post(s.url("/v1/campaigns")).header("content-type", "application/json").header("Idempotency-Key", "camp-1").body(body.to_string()).send();
    let r = post().await.unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let first: Value = r.json().await.unwrap();
    let r = post().await.unwrap();
    assert_eq!(r.status().as_u16(), 200, "the same key and campaign: the existing one");
    let again: Value = r.json().await.unwrap();
    assert_eq!(again["id"], first["id"]);
    assert_eq!(location, format!("/v1/campaigns/{}", first["id"].as_str().unwrap()));
    assert_eq!(first["progress"]["jobs"], 4);
    let t0 = Instant::now();
    let done = loop {
        let v: Value = c.get(s.url(&location)).send().await.unwrap().json().await.unwrap();
        if v["state"] == "succeeded" {
            break v;
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "campaign did not finish: {v}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_eq!(
        (done["states"]["succeeded"].as_i64(), done["progress"]["points"].as_i64(), done["progress"]["max_points"].as_i64()),
        (Some(4), Some(12), Some(12)),
        "{done}"
    );
    let labels: Vec<&str> = done["jobs"].as_array().unwrap().iter().map(|j| j["label"].as_str().unwrap()).collect();
    assert_eq!(labels, ["mode=1 elements=4", "mode=1 elements=6", "mode=2 elements=4", "mode=2 elements=6"]);
    let table: Value = c.get(s.url(&format!("{location}/results"))).send().await.unwrap().json().await.unwrap();
    let rows = table["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    for row in rows {
        let id = row["job_id"].as_str().unwrap();
        let pts: Value = c.get(s.url(&format!("/v1/jobs/{id}/points"))).send().await.unwrap().json().await.unwrap();
        let last = pts["points"].as_array().unwrap().last().unwrap().clone();
        assert_eq!(row["frequency_hz"], last["frequency_hz"], "{row}");
        assert_eq!(row["energy_j"], last["energy_j"], "{row}");
        assert_eq!(row["probe_amplitude"], last["probes"][0]["transverse"], "{row}");
        assert_eq!((row["state"].as_str(), row["points"].as_i64(), row["stop_reason"].as_str()), (Some("succeeded"), Some(3), Some("max_points")));
    }
    // mode 2 of a clamped-clamped beam is well above mode 1 on either mesh
    assert!(rows[2]["frequency_hz"].as_f64().unwrap() > 2.0 * rows[0]["frequency_hz"].as_f64().unwrap(), "{table}");
    let r = c.get(s.url(&format!("{location}/results"))).header("accept", "text/csv").send().await.unwrap();
    assert_eq!(r.headers()["content-type"], "text/csv");
    let csv = r.text().await.unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "job_id,label,mode,elements,state,points,frequency_hz,energy_j,probe_amplitude,stop_reason,error");
    assert_eq!(lines.len(), 5);
    assert!(lines[4].contains(",mode=2 elements=6,2,6,succeeded,3,"), "{csv}");
    s.shutdown().await;
}
