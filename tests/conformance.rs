//! One contract, two backends: every test here runs against SQLite (a temp file) and against
//! PostgreSQL (a fresh database on the server `LIENM_TEST_POSTGRES` names, e.g.
//! `postgres://postgres@127.0.0.1:55432/postgres`; `.ci/run` starts one). Without that
//! variable the PostgreSQL half prints a notice and passes, so the SQLite half still runs
//! anywhere. Separate `Store` handles on one database stand for separate processes or hosts:
//! they share nothing but the database.

use lienm::job::runner::run_job;
use lienm::nnm::{BranchPoint, Checkpoint, StopReason};
use lienm::server::{AppState, Config};
use lienm::store::{JobState, Store, StoreError};
use serde_json::{Value, json};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

static SERIAL: AtomicU64 = AtomicU64::new(0);

/// A fresh, empty database of one backend.
struct Backend {
    url: String,
}

impl Backend {
    fn sqlite(tag: &str) -> Backend {
        let dir = std::env::temp_dir().join(format!("lienm-conf-{tag}-{}-{}", std::process::id(), SERIAL.fetch_add(1, Ordering::Relaxed)));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Backend { url: format!("sqlite://{}", dir.join("lienm.db").display()) }
    }

    /// A new database on the test server, or None (with a notice) when there is no server.
    async fn postgres(tag: &str) -> Option<Backend> {
        let Ok(admin) = std::env::var("LIENM_TEST_POSTGRES") else {
            eprintln!("skipped: LIENM_TEST_POSTGRES is not set (.ci/run starts a PostgreSQL server and sets it)");
            return None;
        };
        // PostgreSQL names hold 63 bytes
        let name = format!("lienm_{}_{}_{}", &tag[..tag.len().min(30)], std::process::id(), SERIAL.fetch_add(1, Ordering::Relaxed));
        let mut c = <sqlx::PgConnection as sqlx::Connection>::connect(&admin).await.expect("LIENM_TEST_POSTGRES: cannot connect");
        sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}"))).execute(&mut c).await.unwrap();
        let base = admin.split('?').next().unwrap();
        let (server, _) = base.rsplit_once('/').unwrap();
        Some(Backend { url: format!("{server}/{name}") })
    }

    /// Another process's handle on the same database.
    async fn open(&self) -> Store {
        Store::open(&self.url).await.unwrap()
    }

    fn config(&self, workers: usize, lease_ms: i64) -> Config {
        Config {
            db: self.url.clone(),
            bind: String::new(),
            workers,
            token: None,
            max_attempts: 3,
            max_db_pages: None,
            insecure: false,
            lease_ms,
            job_threads: None,
        }
    }
}

/// The same test against each backend, as `NAME::sqlite` and `NAME::postgres`.
macro_rules! both {
    ($name:ident) => {
        mod $name {
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                super::$name(super::Backend::sqlite(stringify!($name))).await;
            }

            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                if let Some(b) = super::Backend::postgres(stringify!($name)).await {
                    super::$name(b).await;
                }
            }
        }
    };
}

both!(racing_claimers_never_share_a_job);
both!(a_stale_fence_is_rejected);
both!(seqs_stay_gapless_and_a_repeated_point_counts_once);
both!(the_reaper_takes_back_only_expired_leases);
both!(cancel_reaches_a_job_running_on_another_worker_within_one_heartbeat);
both!(resume_on_another_worker_is_bit_exact);
both!(a_campaign_expands_runs_and_exports_one_table);
both!(a_heartbeat_keeps_a_job_from_the_reaper);
both!(no_nan_or_infinity_is_ever_checkpointed);

fn point(seq: u64, x: f64) -> BranchPoint {
    let checkpoint = Checkpoint {
        seq,
        q_base: vec![x, 1.0, -0.0],
        v_base: Vec::new(),
        period_s: 0.02,
        tangent: vec![0.6, 0.8],
        step: 0.1,
        period_scale_s: 0.02,
        tongue_share: 0.0,
        period_trend: 0.0,
        skipped: None,
        translations: Default::default(),
        preconditioner: None,
    };
    BranchPoint {
        seq,
        period_s: 0.02,
        frequency_hz: 50.0,
        energy_j: 1e-3 * (seq + 1) as f64,
        probes: vec![[0.5, 0.01]],
        multipliers: vec![[1.0, 0.0], [f64::MIN_POSITIVE, -1.0 / 3.0]],
        stable: true,
        iterations: 2,
        residual: 1e-9,
        step: 0.1,
        special: Vec::new(),
        checkpoint,
    }
}

async fn new_job(store: &Store, spec: &str) -> String {
    let id = lienm::store::sqlite::new_job_id();
    store.create_job(&id, "t", spec, JobState::Queued, None).await.unwrap();
    id
}

/// Eight claimers, each its own handle on the database, race for 40 jobs: each job is
/// claimed exactly once.
async fn racing_claimers_never_share_a_job(b: Backend) {
    let store = b.open().await;
    for _ in 0..40 {
        new_job(&store, "{}").await;
    }
    let mut tasks = Vec::new();
    for i in 0..8 {
        let s = b.open().await;
        tasks.push(tokio::spawn(async move {
            let mut got = Vec::new();
            while let Some((id, fence)) = s.claim_next(&format!("claimer-{i}"), 3, 60_000).await.unwrap() {
                got.push((id, fence));
            }
            got
        }));
    }
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.unwrap());
    }
    assert_eq!(all.len(), 40, "every job claimed once");
    let mut ids: Vec<&String> = all.iter().map(|(id, _)| id).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 40, "no job claimed twice");
    assert!(all.iter().all(|(_, f)| *f == 1));
    let running = store.list_jobs(Some(JobState::Running), 0, 100, false).await.unwrap();
    assert_eq!(running.len(), 40);
}

/// A worker whose lease ran out and whose job was taken over cannot store a point, renew the
/// lease or finish the job; the new holder can.
async fn a_stale_fence_is_rejected(b: Backend) {
    let (a, other) = (b.open().await, b.open().await);
    let id = new_job(&a, "{}").await;
    let (got, stale) = a.claim_next("a", 3, 300).await.unwrap().unwrap();
    assert_eq!(got, id);
    a.insert_point(&id, stale, &point(0, 0.1)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(700)).await;
    assert_eq!(other.reap(3).await.unwrap(), 1);
    let (_, fence) = other.claim_next("b", 3, 60_000).await.unwrap().unwrap();
    assert_eq!(fence, stale + 1);
    assert!(matches!(a.insert_point(&id, stale, &point(1, 0.2)).await, Err(StoreError::Fenced { .. })));
    let beat = a.heartbeat(&id, stale, 60_000).await.unwrap();
    assert!(!beat.held);
    assert!(!a.finish(&id, stale, JobState::Succeeded, Some("max_points"), None).await.unwrap());
    assert!(!a.record_model(&id, stale, "se3", "stale").await.unwrap());
    assert!(other.record_model(&id, fence, "se2", "why").await.unwrap());
    other.insert_point(&id, fence, &point(1, 0.3)).await.unwrap();
    let row = other.job(&id).await.unwrap();
    assert_eq!((row.points, row.state, row.attempts), (2, JobState::Running, 2));
    assert_eq!((row.model.as_deref(), row.model_reason.as_deref()), (Some("se2"), Some("why")));
    let cps = other.checkpoints(&id).await.unwrap();
    assert_eq!(lienm::store::checkpoint::decode(&cps[1]).unwrap().q_base[0].to_bits(), 0.3f64.to_bits());
    assert!(other.finish(&id, fence, JobState::Succeeded, Some("max_points"), None).await.unwrap());
}

/// Points go in at seq 0, 1, 2, ... only; the same point sent again (a retry after a commit
/// whose answer was lost) is done already, and is stored once with one event.
async fn seqs_stay_gapless_and_a_repeated_point_counts_once(b: Backend) {
    let s = b.open().await;
    let id = new_job(&s, "{}").await;
    let fence = s.claim(&id, "w", 60_000).await.unwrap().unwrap();
    for seq in 0..3 {
        s.insert_point(&id, fence, &point(seq, seq as f64)).await.unwrap();
    }
    assert!(matches!(s.insert_point(&id, fence, &point(4, 4.0)).await, Err(StoreError::OutOfOrder { stored: 3, .. })));
    // seq 1 again, other bytes: refused; seq 2 again, same bytes: done
    assert!(matches!(s.insert_point(&id, fence, &point(1, 9.0)).await, Err(StoreError::OutOfOrder { .. })));
    assert!(matches!(s.insert_point(&id, fence, &point(2, 9.0)).await, Err(StoreError::OutOfOrder { .. })));
    s.insert_point(&id, fence, &point(2, 2.0)).await.unwrap();
    let seqs: Vec<i64> = s.points(&id, -1, 100).await.unwrap().iter().map(|p| p.seq).collect();
    assert_eq!(seqs, [0, 1, 2]);
    let evs = s.events(&id, 0, 100).await.unwrap();
    assert_eq!(evs.iter().filter(|e| e.1 == "point").count(), 3);
    // event ids rise in commit order
    assert!(evs.windows(2).all(|w| w[0].0 < w[1].0));
    assert_eq!(s.job(&id).await.unwrap().points, 3);
    // every bit of the stored f64 comes back
    let (_, mu, cp) = s.point(&id, 2).await.unwrap().unwrap();
    assert_eq!(mu[1][0].to_bits(), f64::MIN_POSITIVE.to_bits());
    assert_eq!(mu[1][1].to_bits(), (-1.0f64 / 3.0).to_bits());
    assert_eq!(cp.q_base[2].to_bits(), (-0.0f64).to_bits());
}

/// A point holding NaN or an infinity in any of its numbers, its checkpoint included, is
/// refused with an error naming the job, the point and the field; nothing of it is stored, and
/// the finite point after it goes in as the first.
async fn no_nan_or_infinity_is_ever_checkpointed(b: Backend) {
    let s = b.open().await;
    let id = new_job(&s, "{}").await;
    let fence = s.claim(&id, "w", 60_000).await.unwrap().unwrap();
    type Poison = fn(&mut BranchPoint);
    let poisons: [(&str, Poison); 9] = [
        ("period_s", |p| p.period_s = f64::NAN),
        ("period_s", |p| p.residual = f64::INFINITY),
        ("probes", |p| p.probes[0][1] = f64::NAN),
        ("multipliers", |p| p.multipliers[1][0] = f64::NEG_INFINITY),
        ("checkpoint.q_base", |p| p.checkpoint.q_base[2] = f64::NAN),
        ("checkpoint.v_base", |p| p.checkpoint.v_base = vec![0.0, f64::INFINITY, 0.0]),
        ("checkpoint.tangent", |p| p.checkpoint.tangent[1] = f64::NAN),
        ("checkpoint", |p| p.checkpoint.period_s = f64::INFINITY),
        ("checkpoint", |p| p.checkpoint.tongue_share = f64::NAN),
    ];
    for (field, poison) in poisons {
        let mut p = point(0, 0.1);
        poison(&mut p);
        let e = s.insert_point(&id, fence, &p).await.unwrap_err();
        assert!(matches!(&e, StoreError::NonFinite { field: f, seq: 0, .. } if *f == field), "{field}: {e:?}");
        let text = e.to_string();
        assert!(text.contains(&id) && text.contains(field) && text.contains("not finite"), "{text}");
    }
    assert_eq!(s.job(&id).await.unwrap().points, 0);
    assert!(s.points(&id, -1, 10).await.unwrap().is_empty());
    s.insert_point(&id, fence, &point(0, 0.1)).await.unwrap();
    assert_eq!(s.job(&id).await.unwrap().points, 1);
}

/// The reaper interrupts a job whose lease ran out and leaves a live one alone; a job past its
/// attempt budget fails instead; a cancel asked of a dead worker's job ends it cancelled.
async fn the_reaper_takes_back_only_expired_leases(b: Backend) {
    let s = b.open().await;
    let (live, dead, spent, cancelled) = (new_job(&s, "{}").await, new_job(&s, "{}").await, new_job(&s, "{}").await, new_job(&s, "{}").await);
    s.claim(&live, "w1", 60_000).await.unwrap().unwrap();
    s.claim(&dead, "w2", 100).await.unwrap().unwrap();
    s.claim(&cancelled, "w4", 100).await.unwrap().unwrap();
    assert!(s.transition(&cancelled, &[JobState::Running], JobState::Cancelling, None, None).await.unwrap());
    for _ in 0..3 {
        s.claim(&spent, "w3", 100).await.unwrap().unwrap();
        tokio::time::sleep(Duration::from_millis(250)).await;
        s.reap(3).await.unwrap();
    }
    assert_eq!(s.reap(3).await.unwrap(), 0);
    let state = |id: String| {
        let s = s.clone();
        async move { s.job(&id).await.unwrap() }
    };
    assert_eq!(state(live.clone()).await.state, JobState::Running);
    assert_eq!(state(dead.clone()).await.state, JobState::Interrupted);
    let c = state(cancelled).await;
    assert_eq!((c.state, c.stop_reason.as_deref()), (JobState::Cancelled, Some("cancelled")));
    let f = state(spent).await;
    assert_eq!(f.state, JobState::Failed);
    assert!(f.error.unwrap().contains("attempt budget"));
    // the interrupted job is claimable again, the live one is not
    assert_eq!(s.claim_next("w5", 3, 60_000).await.unwrap().map(|c| c.0), Some(dead));
    assert_eq!(s.claim_next("w5", 3, 60_000).await.unwrap(), None);
}

fn tiny_spec(points: usize) -> Value {
    let mut spec: Value = serde_json::from_str(include_str!("../jobs/cc-nnm1-se2.json")).unwrap();
    spec["beam"]["elements"] = 4.into();
    spec["integration"]["steps_per_period"] = 32.into();
    spec["continuation"] = json!({ "max_points": points, "initial_step": 0.05, "max_step": 0.1 });
    spec
}

fn spec_json(points: usize) -> String {
    let spec = lienm::job::JobSpec::from_json(&tiny_spec(points).to_string()).unwrap();
    serde_json::to_string(&spec).unwrap()
}

async fn wait_until(s: &Store, id: &str, what: impl Fn(&lienm::store::JobRow) -> bool, timeout: Duration) -> lienm::store::JobRow {
    let t0 = Instant::now();
    loop {
        let row = s.job(id).await.unwrap();
        if what(&row) {
            return row;
        }
        assert!(t0.elapsed() < timeout, "timed out: job {id} is {} with {} points", row.state, row.points);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// A job runs on process A's worker; process B, which only serves the API, asks for the cancel:
/// B's memory holds no flag of A's, so only the heartbeat can carry it. The job ends
/// cancelled within one heartbeat (a sixth of the lease), plus slack for a busy machine.
async fn cancel_reaches_a_job_running_on_another_worker_within_one_heartbeat(b: Backend) {
    const LEASE_MS: i64 = 3000;
    let heartbeat = Duration::from_millis(LEASE_MS as u64 / 6);
    let api = AppState::open(&b.config(0, LEASE_MS)).await.unwrap();
    let host = AppState::open(&b.config(1, LEASE_MS)).await.unwrap();
    let threads = lienm::server::workers::spawn(1, tokio::runtime::Handle::current(), host.clone());
    let id = new_job(&api.store, &spec_json(400)).await;
    api.notify_work();
    wait_until(&api.store, &id, |r| r.state == JobState::Running && r.points >= 3, Duration::from_secs(30)).await;
    let t0 = Instant::now();
    assert!(api.store.transition(&id, &[JobState::Running], JobState::Cancelling, None, None).await.unwrap());
    assert!(api.cancel_flag(&id).is_none(), "the API process holds no flag of the job");
    let row = wait_until(&api.store, &id, |r| r.state.is_terminal(), Duration::from_secs(10)).await;
    let took = t0.elapsed();
    eprintln!("cancel reached the other worker in {took:?} (heartbeat {heartbeat:?})");
    assert_eq!((row.state, row.stop_reason.as_deref()), (JobState::Cancelled, Some("cancelled")));
    assert!(row.points < 400);
    assert!(took < heartbeat + Duration::from_millis(1500), "{took:?}");
    host.stop_workers();
    tokio::task::spawn_blocking(move || threads.into_iter().for_each(|t| t.join().unwrap())).await.unwrap();
}

/// Runs `job` (held with `fence`) on a blocking thread until it ends or, with `stop_after`,
/// until that many points of this run are stored.
async fn run(store: &Store, job: &str, fence: i64, stop_after: Option<usize>) -> StopReason {
    let (store, job) = (store.clone(), job.to_string());
    let rt = tokio::runtime::Handle::current();
    tokio::task::spawn_blocking(move || {
        let cancel = Arc::new(AtomicBool::new(false));
        let (flag, mut n) = (cancel.clone(), 0);
        let mut on_point = |_: &BranchPoint| {
            n += 1;
            if stop_after.is_some_and(|k| n >= k) {
                flag.store(true, Ordering::Relaxed);
            }
        };
        run_job(&store, &rt, &job, fence, 1, cancel, &mut on_point).unwrap()
    })
    .await
    .unwrap()
}

/// A branch stopped after 11 points on one worker and resumed by another (another handle, as
/// on another host) is bit for bit the uninterrupted branch computed on SQLite.
async fn resume_on_another_worker_is_bit_exact(b: Backend) {
    let reference = {
        let r = Backend::sqlite("resume-ref");
        let s = r.open().await;
        let id = new_job(&s, &spec_json(30)).await;
        let fence = s.claim(&id, "ref", 60_000).await.unwrap().unwrap();
        assert_eq!(run(&s, &id, fence, None).await, StopReason::MaxPoints);
        s.checkpoints(&id).await.unwrap()
    };
    assert_eq!(reference.len(), 30);
    let (first, second) = (b.open().await, b.open().await);
    let id = new_job(&first, &spec_json(30)).await;
    let (_, fence) = first.claim_next("first", 3, 60_000).await.unwrap().unwrap();
    assert_eq!(run(&first, &id, fence, Some(11)).await, StopReason::Cancelled);
    assert!(first.finish(&id, fence, JobState::Interrupted, None, None).await.unwrap());
    assert_eq!(first.job(&id).await.unwrap().points, 11);
    let (again, fence) = second.claim_next("second", 3, 60_000).await.unwrap().unwrap();
    assert_eq!(again, id);
    assert_eq!(run(&second, &id, fence, None).await, StopReason::MaxPoints);
    let got = second.checkpoints(&id).await.unwrap();
    assert_eq!(got.len(), reference.len());
    for (i, (g, w)) in got.iter().zip(&reference).enumerate() {
        assert!(g == w, "checkpoint {i} differs from the uninterrupted run");
    }
}

/// PostgreSQL only (SQLite's notices stay in their process): a commit in one process wakes
/// another's event streams and idle workers through LISTEN/NOTIFY; and a new process's
/// start-up recovery leaves another host's live job alone.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_notifies_other_processes_and_leaves_live_jobs_alone() {
    let Some(b) = Backend::postgres("notify").await else { return };
    let (a, other) = (b.open().await, b.open().await);
    let mut feed = other.subscribe();
    let mut queue = other.subscribe_queue().expect("postgres has a queue feed");
    let id = new_job(&a, "{}").await;
    let got = tokio::time::timeout(Duration::from_secs(5), feed.recv()).await.expect("no notice within 5 s").unwrap();
    assert_eq!(got.job, id);
    tokio::time::timeout(Duration::from_secs(5), queue.recv()).await.expect("no queue notice within 5 s").unwrap();
    a.claim(&id, "a", 60_000).await.unwrap().unwrap();
    // a worker process starting now (its AppState::open recovers) must not steal the job
    let starting = AppState::open(&b.config(1, 60_000)).await.unwrap();
    assert_eq!(starting.store.job(&id).await.unwrap().state, JobState::Running);
    assert_eq!(starting.store.recover(3).await.unwrap(), 0);
    // a bad URL is an error, not a panic
    let e = Store::open("postgres://nobody@127.0.0.1:1/none").await.unwrap_err();
    eprintln!("unreachable server: {e}");
}

/// A campaign of 2 meshes x 2 step counts is stored with its four jobs queued in expansion
/// order; a combination the admission refuses stores nothing and names itself; the jobs run on
/// another handle (another host), and the status and the results table are those of the jobs'
/// own stored points.
async fn a_campaign_expands_runs_and_exports_one_table(b: Backend) {
    use lienm::job::campaign::CampaignSpec;
    use lienm::server::campaigns;
    let (api, worker) = (b.open().await, b.open().await);
    let campaign = |axes: Value| CampaignSpec::from_json(&json!({ "name": "mesh x steps", "base": tiny_spec(3), "axes": axes }).to_string()).unwrap();
    // the model of 4 elements has 9 modes: mode 40 is refused, naming the axis and the combination
    let bad = campaigns::create(&api, &campaign(json!({ "mode": [1, 40], "elements": [4, 6] })), None).await.unwrap_err();
    assert_eq!((bad.status().as_u16(), bad.field_name()), (422, Some("axes.mode")));
    assert!(bad.detail().contains("job 2 (mode=40 elements=4)"), "{}", bad.detail());
    assert!(api.list_jobs(None, 0, 100, false).await.unwrap().is_empty(), "a refused campaign queued a job");
    let c = campaigns::create(&api, &campaign(json!({ "elements": [4, 6], "steps_per_period": [32, 48] })), Some(("k1", "h1"))).await.unwrap();
    assert_eq!(c.axes, ["elements", "steps_per_period"]);
    let (again, hash) = api.campaign_by_key("k1").await.unwrap().unwrap();
    assert_eq!((again.id.as_str(), hash.as_deref()), (c.id.as_str(), Some("h1")));
    let jobs = api.campaign_jobs(&c.id).await.unwrap();
    let labels: Vec<String> = jobs.iter().map(|j| lienm::job::campaign::label(&serde_json::from_str(&j.axes).unwrap())).collect();
    assert_eq!(
        labels,
        ["elements=4 steps_per_period=32", "elements=4 steps_per_period=48", "elements=6 steps_per_period=32", "elements=6 steps_per_period=48"]
    );
    assert!(jobs.iter().all(|j| j.job.state == JobState::Queued && j.last.is_none()));
    assert_eq!(campaigns::view(&c, &jobs)["state"], "queued");
    // claimed in expansion order, each with its own mesh and steps
    for j in &jobs {
        let (id, fence) = worker.claim_next("w", 3, 60_000).await.unwrap().unwrap();
        assert_eq!(id, j.job.id);
        let spec = lienm::job::JobSpec::from_json(&worker.job(&id).await.unwrap().spec).unwrap();
        let a: Value = serde_json::from_str(&j.axes).unwrap();
        assert_eq!((json!(spec.beam.elements), json!(spec.integration.steps_per_period)), (a["elements"].clone(), a["steps_per_period"].clone()));
        assert_eq!(run(&worker, &id, fence, None).await, StopReason::MaxPoints);
        assert!(worker.finish(&id, fence, JobState::Succeeded, Some("max_points"), None).await.unwrap());
    }
    let jobs = api.campaign_jobs(&c.id).await.unwrap();
    let v = campaigns::view(&c, &jobs);
    assert_eq!((v["state"].as_str(), v["states"]["succeeded"].as_i64(), v["progress"]["points"].as_i64()), (Some("succeeded"), Some(4), Some(12)), "{v}");
    let (columns, rows) = campaigns::table(&c, &jobs);
    assert_eq!(columns[..4], ["job_id", "label", "elements", "steps_per_period"]);
    for (j, row) in jobs.iter().zip(&rows) {
        let last = api.points(&j.job.id, -1, 100).await.unwrap().pop().unwrap();
        let cell = |name: &str| row[columns.iter().position(|c| c == name).unwrap()].clone();
        assert_eq!(cell("frequency_hz").as_f64().unwrap().to_bits(), last.frequency_hz.to_bits());
        assert_eq!(cell("energy_j").as_f64().unwrap().to_bits(), last.energy_j.to_bits());
        assert_eq!(cell("probe_amplitude").as_f64().unwrap().to_bits(), last.probes[0].transverse.to_bits());
        assert_eq!((cell("state"), cell("points"), cell("stop_reason")), (json!("succeeded"), json!(3), json!("max_points")));
    }
    // meshes differ, so the branches do: four distinct frequencies
    let mut f: Vec<u64> = rows.iter().map(|r| r[columns.iter().position(|c| c == "frequency_hz").unwrap()].as_f64().unwrap().to_bits()).collect();
    f.dedup();
    assert_eq!(f.len(), 4);
    let csv = campaigns::csv(&columns, &rows);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 5);
    assert!(lines[0].starts_with("job_id,label,elements,steps_per_period,state,points,frequency_hz"), "{}", lines[0]);
    assert!(lines[1].contains(",elements=4 steps_per_period=32,4,32,succeeded,3,"), "{}", lines[1]);
    let back: f64 = lines[1].split(',').nth(6).unwrap().parse().unwrap();
    assert_eq!(back.to_bits(), rows[0][6].as_f64().unwrap().to_bits(), "CSV numbers round-trip");
    assert!(matches!(api.campaign("nope").await, Err(StoreError::NoSuchCampaign(_))));
}

/// A job whose holder stores no point for many leases (a slow point) but beats is left alone
/// by the reaper; once the beats stop, its lease runs out and the reaper takes it back.
async fn a_heartbeat_keeps_a_job_from_the_reaper(b: Backend) {
    let (holder, reaper) = (b.open().await, b.open().await);
    let id = new_job(&holder, "{}").await;
    let fence = holder.claim(&id, "slow", 300).await.unwrap().unwrap();
    let cancel = Arc::new(AtomicBool::new(false));
    let beat = lienm::job::lease::Heartbeat::start(&holder, &tokio::runtime::Handle::current(), &id, fence, 300, cancel.clone());
    for _ in 0..8 {
        tokio::time::sleep(Duration::from_millis(150)).await;
        assert_eq!(reaper.reap(3).await.unwrap(), 0, "a beating holder lost its job");
    }
    assert_eq!(reaper.job(&id).await.unwrap().state, JobState::Running);
    assert!(!cancel.load(Ordering::Relaxed));
    drop(beat);
    tokio::time::sleep(Duration::from_millis(700)).await;
    assert_eq!(reaper.reap(3).await.unwrap(), 1);
    assert_eq!(reaper.job(&id).await.unwrap().state, JobState::Interrupted);
}
