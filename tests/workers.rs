//! Faults with real `lienm worker` processes on one PostgreSQL database (the server
//! `LIENM_TEST_POSTGRES` names; skipped with a notice without it): three workers with 2 s
//! leases; the worker holding a job is killed with SIGKILL, then the next holder is stopped
//! with SIGSTOP past its lease and continued. Another worker takes the job over each time, the
//! stale one's next commit is fenced, and the branch is bit for bit the uninterrupted one.
//! A restart of the database server mid-job fails no job. Also measures how fast fenced
//! points commit. The tests take turns: one restarts the server the others use. `lienm run`
//! holds its lease like a worker (a cancel from another process reaches it); on SQLite, a
//! second process on the same file leaves a live process's job alone and recovers a killed
//! one's at once; `--exit-when-idle` workers end once the queue is empty.

use lienm::store::{JobState, Store};
use serde_json::{Value, json};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

static TURN: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// A new database on the test server, or None (with a notice) when there is no server.
async fn postgres(tag: &str) -> Option<String> {
    let Ok(admin) = std::env::var("LIENM_TEST_POSTGRES") else {
        eprintln!("skipped: LIENM_TEST_POSTGRES is not set (.ci/run starts a PostgreSQL server and sets it)");
        return None;
    };
    let name = format!("lienm_w_{tag}_{}", std::process::id());
    let mut c = <sqlx::PgConnection as sqlx::Connection>::connect(&admin).await.expect("LIENM_TEST_POSTGRES: cannot connect");
    sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}"))).execute(&mut c).await.unwrap();
    let (server, _) = admin.split('?').next().unwrap().rsplit_once('/').unwrap();
    Some(format!("{server}/{name}"))
}

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("lienm-workers-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn tiny_spec(points: usize) -> Value {
    let mut spec: Value = serde_json::from_str(include_str!("../jobs/cc-nnm1-se2.json")).unwrap();
    spec["beam"]["elements"] = 4.into();
    spec["integration"]["steps_per_period"] = 32.into();
    spec["continuation"] = json!({ "max_points": points, "initial_step": 0.05, "max_step": 0.1 });
    spec
}

/// The uninterrupted branch, by `lienm run` on SQLite.
async fn reference(spec: &Value, dir: &std::path::Path) -> Vec<Vec<u8>> {
    let db = dir.join("ref.db").to_string_lossy().into_owned();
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
    let store = Store::open(&db).await.unwrap();
    store.checkpoints(v["job_id"].as_str().unwrap()).await.unwrap()
}

struct Worker(Child);

impl Worker {
    fn start(db: &str, log: &std::path::Path) -> Worker {
        Self::with_lease(db, log, "2")
    }

    fn with_lease(db: &str, log: &std::path::Path, lease_s: &str) -> Worker {
        let mut child = Command::new(env!("CARGO_BIN_EXE_lienm"))
            .args(["worker", "--db", db, "--lease-s", lease_s, "--max-attempts", "10"])
            .env("RUST_LOG", "lienm=info")
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        assert!(line.starts_with("lienm: worker running"), "{line:?}");
        Worker(child)
    }

    fn signal(&self, sig: &str) {
        assert!(Command::new("kill").args([sig, &self.0.id().to_string()]).status().unwrap().success());
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// (lease owner, fence, points, state) of the job.
async fn holder(pool: &sqlx::PgPool, id: &str) -> (Option<String>, i64, i64, String) {
    sqlx::query_as("SELECT lease_owner, fence, points, state FROM jobs WHERE id = $1").bind(id).fetch_one(pool).await.unwrap()
}

fn pid_of(owner: &str) -> u32 {
    owner.split('/').nth(1).and_then(|p| p.parse().ok()).unwrap_or_else(|| panic!("owner {owner:?}"))
}

/// Waits until the job is held with a fence above `fence` and has `points` points; the holder.
async fn held_after(pool: &sqlx::PgPool, id: &str, fence: i64, points: i64, timeout: Duration) -> (String, i64, i64) {
    let t0 = Instant::now();
    loop {
        let (owner, f, n, state) = holder(pool, id).await;
        if let Some(o) = owner.filter(|_| f > fence && n >= points && state == "running") {
            return (o, f, n);
        }
        assert!(t0.elapsed() < timeout, "timed out: fence {f}, {n} points, {state}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_nine_and_sigstop_of_workers_then_the_branch_is_bit_identical() {
    let _turn = TURN.lock().await;
    let Some(db) = postgres("faults").await else { return };
    let dir = temp_dir("faults");
    let spec = tiny_spec(250);
    let want = reference(&spec, &dir).await;
    assert_eq!(want.len(), 250);
    let workers: Vec<Worker> = (0..3).map(|i| Worker::start(&db, &dir.join(format!("worker-{i}.log")))).collect();
    let store = Store::open(&db).await.unwrap();
    let Store::Postgres(pg) = &store else { unreachable!("a postgres URL") };
    let id = lienm::store::sqlite::new_job_id();
    let canonical = serde_json::to_string(&lienm::job::JobSpec::from_json(&spec.to_string()).unwrap()).unwrap();
    store.create_job(&id, "faults", &canonical, JobState::Queued, None).await.unwrap();
    let by_pid = |pid: u32| workers.iter().find(|w| w.0.id() == pid).expect("a worker of ours holds the job");

    // F1: kill -9 of the holder mid-job; another worker takes over after the lease
    let (owner, fence, _) = held_after(&pg.pool, &id, 0, 20, Duration::from_secs(30)).await;
    let killed = pid_of(&owner);
    by_pid(killed).signal("-KILL");
    let t_kill = Instant::now();
    let (owner, fence, at) = held_after(&pg.pool, &id, fence, 0, Duration::from_secs(30)).await;
    let takeover = t_kill.elapsed();
    assert_ne!(pid_of(&owner), killed);
    eprintln!("kill -9: taken over after {takeover:?} (lease 2 s) at point {at}");

    // F2: SIGSTOP of the new holder past its lease, then SIGCONT: its next commit is fenced
    held_after(&pg.pool, &id, fence - 1, at + 20, Duration::from_secs(30)).await;
    let stopped = pid_of(&owner);
    by_pid(stopped).signal("-STOP");
    let t_stop = Instant::now();
    let (third, _, at) = held_after(&pg.pool, &id, fence, 0, Duration::from_secs(30)).await;
    assert!(![killed, stopped].contains(&pid_of(&third)));
    eprintln!("SIGSTOP: taken over after {:?} at point {at}", t_stop.elapsed());
    by_pid(stopped).signal("-CONT");

    let t0 = Instant::now();
    loop {
        let row = store.job(&id).await.unwrap();
        if row.state.is_terminal() {
            assert_eq!(row.state, JobState::Succeeded, "{row:?}");
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "job still {} with {} points", row.state, row.points);
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let seqs: Vec<i64> = store.points(&id, -1, 1000).await.unwrap().iter().map(|p| p.seq).collect();
    assert_eq!(seqs, (0..250).collect::<Vec<i64>>(), "no gap, no duplicate");
    let got = store.checkpoints(&id).await.unwrap();
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!(g == w, "checkpoint {i} differs from the uninterrupted run");
    }
    let point_events = store.events(&id, 0, 10_000).await.unwrap().iter().filter(|e| e.1 == "point").count();
    assert_eq!(point_events, 250, "one event per stored point");
    // the continued worker found itself fenced off and said so
    let log = std::fs::read_to_string(dir.join(format!("worker-{}.log", workers.iter().position(|w| w.0.id() == stopped).unwrap()))).unwrap();
    assert!(log.contains("fenced off") || log.contains("lease lost"), "{log}");
}

/// Fenced point commits of one worker, and of four at once on four jobs, with checkpoints of a
/// real size (90 + 90 numbers, about 1.5 KB, and 12 multiplier pairs).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fenced_point_commits_per_second() {
    let _turn = TURN.lock().await;
    let Some(db) = postgres("rate").await else { return };
    let store = Store::open(&db).await.unwrap();
    let point = |seq: u64| lienm::nnm::BranchPoint {
        seq,
        period_s: 0.02,
        frequency_hz: 50.0,
        energy_j: 1e-3,
        probes: vec![[0.5, 0.01]],
        multipliers: vec![[1.0, 0.0]; 12],
        stable: true,
        iterations: 2,
        residual: 1e-9,
        step: 0.1,
        special: Vec::new(),
        checkpoint: lienm::nnm::Checkpoint {
            seq,
            q_base: vec![seq as f64; 90],
            v_base: Vec::new(),
            period_s: 0.02,
            tangent: vec![0.1; 90],
            step: 0.1,
            period_scale_s: 0.02,
            tongue_share: 0.0,
            period_trend: 0.0,
            skipped: None,
            translations: Default::default(),
            preconditioner: None,
        },
    };
    let mut rates = Vec::new();
    for writers in [1u64, 4] {
        let n = 200;
        let mut tasks = Vec::new();
        let t0 = Instant::now();
        for _ in 0..writers {
            let s = store.clone();
            let id = lienm::store::sqlite::new_job_id();
            s.create_job(&id, "rate", "{}", JobState::Queued, None).await.unwrap();
            let fence = s.claim(&id, "rate", 60_000).await.unwrap().unwrap();
            tasks.push(tokio::spawn(async move {
                for seq in 0..n {
                    s.insert_point(&id, fence, &point(seq)).await.unwrap();
                }
            }));
        }
        for t in tasks {
            t.await.unwrap();
        }
        let rate = (n * writers) as f64 / t0.elapsed().as_secs_f64();
        eprintln!("{writers} writer(s): {rate:.0} fenced point commits/s (fsync as the server is set)");
        rates.push(rate);
    }
    assert!(rates.iter().all(|r| *r > 20.0), "{rates:?}");
}

/// `pg_ctl restart -m immediate` (the command `LIENM_TEST_PG_RESTART` holds; `.ci/run` sets it)
/// while a worker runs a job: the worker's writes and heartbeats retry through the restart,
/// the job succeeds, and its branch is the uninterrupted one.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_database_restart_mid_job_fails_no_job() {
    let _turn = TURN.lock().await;
    let Some(db) = postgres("restart").await else { return };
    let Ok(restart) = std::env::var("LIENM_TEST_PG_RESTART") else {
        eprintln!("skipped: LIENM_TEST_PG_RESTART is not set (.ci/run sets it to a pg_ctl restart)");
        return;
    };
    let dir = temp_dir("restart");
    let spec = tiny_spec(400);
    let want = reference(&spec, &dir).await;
    let _worker = Worker::with_lease(&db, &dir.join("worker.log"), "10");
    let id = lienm::store::sqlite::new_job_id();
    let canonical = serde_json::to_string(&lienm::job::JobSpec::from_json(&spec.to_string()).unwrap()).unwrap();
    {
        let store = Store::open(&db).await.unwrap();
        store.create_job(&id, "restart", &canonical, JobState::Queued, None).await.unwrap();
        let Store::Postgres(pg) = &store else { unreachable!("a postgres URL") };
        held_after(&pg.pool, &id, 0, 20, Duration::from_secs(30)).await;
    }
    let t0 = Instant::now();
    let ok = Command::new("sh").args(["-c", &restart]).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::null()).status().unwrap();
    assert!(ok.success(), "{restart}");
    eprintln!("database restarted in {:?}", t0.elapsed());
    let store = Store::open(&db).await.unwrap();
    let t0 = Instant::now();
    let row = loop {
        let row = store.job(&id).await.unwrap();
        if row.state.is_terminal() {
            break row;
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "job still {} with {} points", row.state, row.points);
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let log = std::fs::read_to_string(dir.join("worker.log")).unwrap();
    assert_eq!(row.state, JobState::Succeeded, "{row:?}\n{log}");
    let got = store.checkpoints(&id).await.unwrap();
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!(g == w, "checkpoint {i} differs from the uninterrupted run");
    }
    assert!(log.contains("retrying"), "the worker never saw the restart:\n{log}");
}

/// Waits until `what` holds of the job; the row.
async fn until(store: &Store, id: &str, what: impl Fn(&lienm::store::JobRow) -> bool, timeout: Duration) -> lienm::store::JobRow {
    let t0 = Instant::now();
    loop {
        let row = store.job(id).await.unwrap();
        if what(&row) {
            return row;
        }
        assert!(t0.elapsed() < timeout, "timed out: job {id} is {} with {} points", row.state, row.points);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// `lienm run` on PostgreSQL with 1 s leases while this process reaps every 100 ms: the job
/// stays the CLI's (one attempt, fence 1), and a cancel asked by another process, which only
/// the heartbeat can carry, stops it within a few beats.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lienm_run_holds_its_lease_and_hears_a_cancel() {
    let _turn = TURN.lock().await;
    let Some(db) = postgres("cli_lease").await else { return };
    let mut child = Command::new(env!("CARGO_BIN_EXE_lienm"))
        .args(["run", "-", "--db", &db, "--lease-s", "1", "--json"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::io::Write::write_all(&mut child.stdin.take().unwrap(), tiny_spec(100_000).to_string().as_bytes()).unwrap();
    let store = Store::open(&db).await.unwrap();
    let t0 = Instant::now();
    let id = loop {
        if let Some((_, row)) = store.list_jobs(None, 0, 1, false).await.unwrap().pop() {
            break row.id;
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "lienm run stored no job");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    // three leases long, with the reaper running
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(3) {
        store.reap(3).await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let row = store.job(&id).await.unwrap();
    assert_eq!((row.state, row.attempts, row.fence), (JobState::Running, 1, 1), "{row:?}");
    assert!(store.transition(&id, &[JobState::Running], JobState::Cancelling, None, None).await.unwrap());
    let t_cancel = Instant::now();
    let out = child.wait_with_output().unwrap();
    let took = t_cancel.elapsed();
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((v["state"].as_str(), v["stop_reason"].as_str()), (Some("cancelled"), Some("cancelled")), "{v}");
    eprintln!("cancel reached lienm run in {took:?} (heartbeat every 167 ms)");
    assert!(took < Duration::from_secs(10), "{took:?}");
}

/// Two `lienm worker` processes on one SQLite file: the second one's start-up leaves the
/// first one's live job alone; after a kill -9 of the first, a new process recovers the job at
/// once (its holder was a process of this host that is gone), not after the 60 s lease.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_process_on_a_sqlite_file_leaves_live_jobs_alone() {
    let dir = temp_dir("sqlite-share");
    let db = dir.join("lienm.db").to_string_lossy().into_owned();
    let store = Store::open(&db).await.unwrap();
    let id = lienm::store::sqlite::new_job_id();
    let canonical = serde_json::to_string(&lienm::job::JobSpec::from_json(&tiny_spec(100_000).to_string()).unwrap()).unwrap();
    store.create_job(&id, "share", &canonical, JobState::Queued, None).await.unwrap();
    let first = Worker::with_lease(&db, &dir.join("first.log"), "60");
    let row = until(&store, &id, |r| r.state == JobState::Running && r.points >= 3, Duration::from_secs(30)).await;
    assert_eq!(row.fence, 1);
    let second = Worker::with_lease(&db, &dir.join("second.log"), "60");
    let before = store.job(&id).await.unwrap().points;
    until(&store, &id, |r| r.points >= before + 5, Duration::from_secs(30)).await;
    let row = store.job(&id).await.unwrap();
    assert_eq!((row.state, row.fence, row.attempts), (JobState::Running, 1, 1), "the second process took the live job: {row:?}");
    drop(second);
    first.signal("-KILL");
    drop(first);
    let t0 = Instant::now();
    let _third = Worker::with_lease(&db, &dir.join("third.log"), "60");
    let row = until(&store, &id, |r| r.fence == 2 && r.state == JobState::Running, Duration::from_secs(20)).await;
    eprintln!("a killed process's job was running again {:?} after a new start", t0.elapsed());
    assert_eq!(row.attempts, 2);
}

/// `lienm worker --exit-when-idle` runs what is queued and exits 0 once nothing is left.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_exits_when_idle() {
    let dir = temp_dir("idle");
    let db = dir.join("lienm.db").to_string_lossy().into_owned();
    let store = Store::open(&db).await.unwrap();
    let canonical = serde_json::to_string(&lienm::job::JobSpec::from_json(&tiny_spec(5).to_string()).unwrap()).unwrap();
    let mut ids = Vec::new();
    for _ in 0..3 {
        let id = lienm::store::sqlite::new_job_id();
        store.create_job(&id, "idle", &canonical, JobState::Queued, None).await.unwrap();
        ids.push(id);
    }
    let out = Command::new(env!("CARGO_BIN_EXE_lienm"))
        .args(["worker", "--db", &db, "--concurrency", "2", "--exit-when-idle"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(out.success());
    for id in &ids {
        let row = store.job(id).await.unwrap();
        assert_eq!((row.state, row.points), (JobState::Succeeded, 5), "{row:?}");
    }
}
