//! Fuzzed readers (issue 28): every file brickgrasp reads, mutated at random from real
//! seeds, must give a value or an error, never a panic, a hang or an unbounded
//! allocation. Targets: the URDF reader with its meshes, the mesh loader, the TOML
//! config, the checkpoint (`meta.json`, `agent.safetensors`), the replay file, and the
//! run-folder readers (`metrics.csv`, `done.json`, `final_eval.csv`, `config.toml`, an
//! experiment's `manifest.json`).
//!
//! A mutation fuzzer on stable Rust, not `cargo fuzz` (see docs/reliability.md for why):
//! seeded byte and token mutations (bit flips, interesting bytes, numbers swapped for
//! extremes, deleted, duplicated and spliced ranges, truncation), stacked 1 to 4 deep.
//! Allocations over [`ALLOCATION_LIMIT`] abort the process naming the target and the
//! input; an input that runs over [`HANG_S`] aborts it the same way (the input is
//! saved under `target/fuzz-findings/`).
//!
//! In CI each target runs a fixed number of inputs from a fixed seed. The long runs:
//! `BRICKGRASP_FUZZ_SECONDS=600 BRICKGRASP_FUZZ_TARGETS=config,urdf cargo test --release
//! --test fuzz_inputs -- --ignored --nocapture fuzz_for_a_while`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// The largest single allocation a reader may make on these small inputs.
const ALLOCATION_LIMIT: usize = 1 << 30;
/// An input that takes longer than this hangs.
const HANG_S: u64 = 60;

/// Refuses (and reports) any allocation over [`ALLOCATION_LIMIT`].
struct Bounded;

static CURRENT: Mutex<String> = Mutex::new(String::new());
static CURRENT_INPUT: Mutex<Vec<u8>> = Mutex::new(Vec::new());

// SAFETY: defers to the system allocator; only refuses oversized requests.
unsafe impl GlobalAlloc for Bounded {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > ALLOCATION_LIMIT {
            let msg = b"fuzz: an allocation over 1 GiB (the input under test is named below)\n";
            // SAFETY: writes a static buffer to stderr; allocates nothing.
            unsafe { libc::write(2, msg.as_ptr().cast(), msg.len()) };
            if let Ok(name) = CURRENT.try_lock() {
                // SAFETY: as above.
                unsafe { libc::write(2, name.as_ptr().cast(), name.len()) };
            }
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's layout is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > ALLOCATION_LIMIT {
            // SAFETY: reports through `alloc`, which refuses it.
            return unsafe {
                self.alloc(Layout::from_size_align_unchecked(new_size, layout.align()))
            };
        }
        // SAFETY: as `System.realloc` requires, from the caller.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Bounded = Bounded;

/// Milliseconds since [`epoch`] when the input under test started (0: none running).
static STARTED_MS: AtomicU64 = AtomicU64::new(0);

fn epoch() -> Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

fn findings_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("target/fuzz-findings")
}

/// Save the input under test as `name` and say where.
fn save_finding(name: &str, input: &[u8]) -> PathBuf {
    let dir = findings_dir();
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(name.replace([' ', '/', ':'], "_"));
    let _ = std::fs::write(&path, input);
    path
}

/// Abort the process when an input runs past [`HANG_S`]: a hang is a finding.
fn start_watchdog() {
    static STARTED: OnceLock<()> = OnceLock::new();
    STARTED.get_or_init(|| {
        std::thread::spawn(|| loop {
            std::thread::sleep(Duration::from_secs(1));
            let t = STARTED_MS.load(Ordering::SeqCst);
            let now = epoch().elapsed().as_millis() as u64;
            if t > 0 && now.saturating_sub(t) > HANG_S * 1000 {
                let name = CURRENT.lock().map(|n| n.clone()).unwrap_or_default();
                let input = CURRENT_INPUT.lock().map(|i| i.clone()).unwrap_or_default();
                let path = save_finding(&format!("hang-{name}"), &input);
                eprintln!("fuzz: {name} ran over {HANG_S} s: saved {}", path.display());
                std::process::abort();
            }
        });
    });
}

/// Numbers that break readers.
const NUMBERS: [&str; 18] = [
    "0",
    "-0",
    "-1",
    "1",
    "1e308",
    "-1e308",
    "1e-320",
    "nan",
    "inf",
    "-inf",
    "NaN",
    "18446744073709551616",
    "18446744073709551615",
    "9223372036854775807",
    "4294967296",
    "65536",
    "1e9",
    "0.0",
];
/// Bytes that are syntax in TOML, XML, JSON, CSV and OBJ.
const SYNTAX: &[u8] = b"0123456789-+.eE\"'<>/=[]{},:#\n \t\\&;";

/// `seed` under 1 to 4 random mutations; `others` are splice donors.
fn mutate(rng: &mut ChaCha8Rng, seed: &[u8], others: &[Vec<u8>]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let len = b.len();
        let at = if len == 0 {
            0
        } else {
            rng.random_range(0..len)
        };
        match rng.random_range(0..10) {
            0 if len > 0 => b[at] ^= 1 << rng.random_range(0..8),
            1 if len > 0 => b[at] = rng.random(),
            2 if len > 0 => b[at] = SYNTAX[rng.random_range(0..SYNTAX.len())],
            3 if len > 0 => {
                let end = (at + rng.random_range(1..=16)).min(len);
                b.drain(at..end);
            }
            4 => {
                let n = rng.random_range(1..=8);
                let bytes: Vec<u8> = (0..n)
                    .map(|_| SYNTAX[rng.random_range(0..SYNTAX.len())])
                    .collect();
                b.splice(at..at, bytes);
            }
            5 if len > 0 => {
                let end = (at + rng.random_range(1..=64)).min(len);
                let chunk = b[at..end].to_vec();
                let to = rng.random_range(0..=b.len());
                b.splice(to..to, chunk);
            }
            6 | 7 => {
                // A number, or the digits at a random place, swapped for an extreme.
                let digits: Vec<usize> = (0..len).filter(|&i| b[i].is_ascii_digit()).collect();
                if digits.is_empty() {
                    continue;
                }
                let mut s = digits[rng.random_range(0..digits.len())];
                while s > 0 && (b[s - 1].is_ascii_digit() || b[s - 1] == b'.') {
                    s -= 1;
                }
                let mut e = s;
                while e < len && (b[e].is_ascii_digit() || b[e] == b'.' || b[e] == b'e') {
                    e += 1;
                }
                let n = NUMBERS[rng.random_range(0..NUMBERS.len())];
                b.splice(s..e, n.bytes());
            }
            8 if !others.is_empty() => {
                let donor = &others[rng.random_range(0..others.len())];
                if donor.is_empty() {
                    continue;
                }
                let from = rng.random_range(0..donor.len());
                let end = (from + rng.random_range(1..=128)).min(donor.len());
                let to_end = (at + rng.random_range(0..=32)).min(len);
                b.splice(at..to_end, donor[from..end].iter().copied());
            }
            _ => b.truncate(at),
        }
    }
    b
}

/// What a target does with one input, in its own scratch folder.
type Reader = Box<dyn Fn(&[u8], &Path)>;

/// A fuzz target: its name, its seeds, and the reader it drives with one input.
struct Target {
    name: &'static str,
    seeds: Vec<Vec<u8>>,
    run: Reader,
}

/// Drive `target` with `inputs` mutated inputs from `seed` (or until `until`); every
/// panic is saved and listed. Returns the inputs run and the failures.
fn fuzz(target: &Target, seed: u64, inputs: u64, until: Option<Instant>) -> (u64, Vec<String>) {
    start_watchdog();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let scratch = tempfile::tempdir().expect("tmp");
    let mut failures = Vec::new();
    let mut done = 0;
    // The seeds themselves first: they must pass.
    let mut queue: Vec<Vec<u8>> = target.seeds.clone();
    while until.map_or(done < inputs, |t| Instant::now() < t) {
        let input = queue.pop().unwrap_or_else(|| {
            let s = &target.seeds[rng.random_range(0..target.seeds.len())];
            mutate(&mut rng, s, &target.seeds)
        });
        let label = format!("{}-seed{seed}-input{done}", target.name);
        if let Ok(mut c) = CURRENT.lock() {
            c.clone_from(&label);
            c.push('\n');
        }
        if let Ok(mut c) = CURRENT_INPUT.lock() {
            c.clone_from(&input);
        }
        let dir = scratch.path().join(format!("{done}"));
        std::fs::create_dir_all(&dir).expect("scratch");
        STARTED_MS.store(
            epoch().elapsed().as_millis().max(1) as u64,
            Ordering::SeqCst,
        );
        let result =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (target.run)(&input, &dir)));
        STARTED_MS.store(0, Ordering::SeqCst);
        let _ = std::fs::remove_dir_all(&dir);
        if let Err(panic) = result {
            let msg = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            let path = save_finding(&label, &input);
            failures.push(format!(
                "{label}: panicked ({msg}); input saved to {}",
                path.display()
            ));
        }
        done += 1;
    }
    (done, failures)
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn read(path: impl AsRef<Path>) -> Vec<u8> {
    let p = root().join(path);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// An error from a reader must be one line.
fn one_line<T>(r: brickgrasp::Result<T>) {
    if let Err(e) = r {
        let msg = e.to_string();
        assert!(!msg.contains('\n'), "a multi-line error: {msg}");
    }
}

fn config_target() -> Target {
    let mut seeds: Vec<Vec<u8>> = [
        "assets/configs/study.toml",
        "assets/configs/iiwa-2fgp20.toml",
    ]
    .iter()
    .map(read)
    .collect();
    let defaults = brickgrasp::config::Config::default()
        .to_toml()
        .expect("toml");
    seeds.push(defaults.into_bytes());
    Target {
        name: "config",
        seeds,
        run: Box::new(|input, _| {
            let text = String::from_utf8_lossy(input);
            let parsed = brickgrasp::config::Config::from_toml_str(&text, "fuzz.toml");
            if let Ok(cfg) = &parsed {
                one_line(cfg.validate());
                // What a run folder's saved config goes through on resume.
                if let Ok(toml) = cfg.to_toml() {
                    one_line(brickgrasp::config::Config::from_saved_toml(&toml, "saved"));
                }
            }
            one_line(parsed);
            one_line(brickgrasp::config::Config::from_saved_toml(
                &text,
                "fuzz.toml",
            ));
        }),
    }
}

const TOY: &str = "tests/fixtures/toy7_description";

/// Where the toy arm's meshes resolve from: its own folder, and `package://` under the
/// fixtures.
fn toy_mesh_paths() -> brickgrasp::robot::mesh::MeshPaths {
    brickgrasp::robot::mesh::MeshPaths::new(
        Some(root().join(format!("{TOY}/urdf"))),
        &[root().join("tests/fixtures").display().to_string()],
    )
}

fn urdf_target() -> Target {
    Target {
        name: "urdf",
        seeds: vec![
            read(format!("{TOY}/urdf/toy7.urdf")),
            read("assets/kr50_r2500.urdf"),
        ],
        run: Box::new(|input, _| {
            use brickgrasp::config::MeshCollision;
            let text = String::from_utf8_lossy(input);
            for tcp in ["tcp", "tool0"] {
                one_line(brickgrasp::robot::Robot::from_urdf_str_with(
                    &text,
                    tcp,
                    toy_mesh_paths(),
                    MeshCollision::ConvexHull,
                ));
            }
        }),
    }
}

fn mesh_target() -> Target {
    let names = ["base.obj", "link.stl", "flange.dae", "fork.obj"];
    Target {
        name: "mesh",
        seeds: names
            .iter()
            .map(|n| read(format!("{TOY}/meshes/{n}")))
            .collect(),
        run: Box::new(|input, dir| {
            use brickgrasp::config::MeshCollision;
            use brickgrasp::robot::mesh::{convex_pieces, read_mesh, scaled};
            // The loader picks the format by extension or contents: try each.
            for ext in ["obj", "stl", "dae"] {
                let p = dir.join(format!("m.{ext}"));
                std::fs::write(&p, input).expect("write");
                if let Ok(m) = read_mesh(&p) {
                    let _ = convex_pieces(&m.mesh, MeshCollision::ConvexHull);
                    let _ = convex_pieces(
                        &scaled(&m.mesh, [1.0, -1.0, 0.5]),
                        MeshCollision::ConvexHull,
                    );
                }
            }
        }),
    }
}

/// A finished run of the point task (checkpoint with its replay file, metrics, final
/// evaluation, done.json), made once per test binary.
fn point_run() -> &'static Path {
    static RUN: OnceLock<tempfile::TempDir> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tmp");
        let mut cfg = brickgrasp::config::Config::default();
        cfg.task.kind = brickgrasp::config::TaskKind::Point;
        cfg.env.worlds = 2;
        cfg.env.threads = 1;
        cfg.agent.hidden = vec![16, 16];
        cfg.agent.batch_size = 32;
        cfg.agent.buffer_size = 2000;
        cfg.train.episodes = 12;
        cfg.train.minutes = 0.0;
        cfg.train.learning_starts = 100;
        cfg.train.eval_every_episodes = 4;
        cfg.train.eval_episodes = 2;
        cfg.train.final_eval_episodes = 3;
        cfg.train.update_threads = 1;
        let make = brickgrasp::task::env_factory(&cfg).expect("env");
        brickgrasp::train::run(
            &cfg,
            &make,
            dir.path(),
            brickgrasp::train::Start::New,
            &mut brickgrasp::train::Silent,
        )
        .expect("train");
        dir
    })
    .path()
}

/// Copy the files of `from` (one level, and its checkpoint/) into `to`.
fn copy_run(from: &Path, to: &Path) {
    for sub in ["", "checkpoint"] {
        let (src, dst) = (from.join(sub), to.join(sub));
        std::fs::create_dir_all(&dst).expect("mkdir");
        for e in std::fs::read_dir(&src).expect("ls").flatten() {
            if e.path().is_file() {
                std::fs::copy(e.path(), dst.join(e.file_name())).expect("copy");
            }
        }
    }
}

/// A target that writes its input over the run file `file` of a copy of the point run,
/// then drives `read` on that folder.
fn run_file_target(name: &'static str, files: &'static [&'static str], read: fn(&Path)) -> Target {
    let run = point_run();
    Target {
        name,
        seeds: files.iter().map(|f| read_file(&run.join(f))).collect(),
        run: Box::new(move |input, dir| {
            copy_run(point_run(), dir);
            // Which file this input stands for: the seed it is closest to in length.
            let file = files
                .iter()
                .min_by_key(|f| {
                    let n = std::fs::metadata(point_run().join(f)).map_or(0, |m| m.len());
                    n.abs_diff(input.len() as u64)
                })
                .expect("a file");
            std::fs::write(dir.join(file), input).expect("write");
            read(dir);
        }),
    }
}

fn read_file(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn read_checkpoint(dir: &Path) {
    one_line(brickgrasp::train::load_policy(dir).map(|_| ()));
    if let Ok(ck) = brickgrasp::train::Checkpoint::load(dir) {
        let a = &ck.meta.config.agent;
        if let Ok(mut sac) =
            brickgrasp::agent::Sac::new(a, ck.meta.agent.obs_dim, ck.meta.agent.act_dim, 0)
        {
            one_line(ck.restore_agent(&mut sac));
        }
        one_line(ck.normalizer().map(|_| ()));
    }
}

fn read_replay(dir: &Path) {
    let Ok(ck) = brickgrasp::train::Checkpoint::load(dir) else {
        return;
    };
    let cfg = &ck.meta.config;
    let (obs, act, goal) = (ck.meta.agent.obs_dim, ck.meta.agent.act_dim, 2);
    let k = cfg.agent.her_k_for(goal);
    let buffer =
        brickgrasp::agent::ReplayBuffer::with_hindsight(cfg.agent.buffer_size, obs, act, goal, k);
    let Ok(mut buffer) = buffer.with_n_step(cfg.agent.n_step, cfg.agent.gamma) else {
        return;
    };
    let c = ck.meta.counters;
    let stamp = [
        (
            "format_version",
            brickgrasp::train::state::FORMAT_VERSION.to_string(),
        ),
        ("updates", c.updates.to_string()),
        ("env_steps", c.env_steps.to_string()),
    ];
    let path = dir.join("checkpoint/replay.safetensors");
    one_line(buffer.restore(&path, &stamp).map(|_| ()));
    // A restored buffer must sample without panicking.
    if !buffer.is_empty() {
        let mut rng = brickgrasp::seed::Rng::seed_from_u64(1);
        let norm = brickgrasp::agent::Normalizer::new(obs, None);
        one_line(buffer.sample(&mut rng, 8, &norm).map(|_| ()));
    }
}

fn read_run_folder(dir: &Path) {
    use brickgrasp::report::runs;
    one_line(runs::load_run(dir).map(|_| ()));
    one_line(runs::read_done(dir).map(|_| ()));
    one_line(runs::read_run_config_keys(dir).map(|_| ()));
    one_line(runs::read_metrics_csv(&dir.join("metrics.csv")).map(|_| ()));
    one_line(runs::read_outcomes_csv(&dir.join("final_eval.csv")).map(|_| ()));
    one_line(brickgrasp::run_dir::Done::read(dir).map(|_| ()));
    let _ = brickgrasp::run_dir::RunState::of(dir);
    let _ = runs::last_episode(dir);
    one_line(brickgrasp::train::MetricsLog::resume(&dir.join("metrics.csv"), 6).map(|_| ()));
    one_line(brickgrasp::train::load_run_config(dir).map(|_| ()));
}

fn manifest_target() -> Target {
    Target {
        name: "manifest",
        seeds: vec![read("assets/study-cost/manifest.json")],
        run: Box::new(|input, dir| {
            std::fs::write(dir.join("manifest.json"), input).expect("write");
            if let Ok(mut m) = brickgrasp::experiment::Manifest::read(dir) {
                let _ = m.outcome();
                m.close_from_folders(dir);
            }
            one_line(brickgrasp::experiment::Manifest::read(dir).map(|_| ()));
            one_line(brickgrasp::experiment::close_manifest(dir).map(|_| ()));
        }),
    }
}

fn targets() -> Vec<Target> {
    vec![
        config_target(),
        urdf_target(),
        mesh_target(),
        run_file_target(
            "checkpoint",
            &["checkpoint/meta.json", "checkpoint/agent.safetensors"],
            read_checkpoint,
        ),
        run_file_target("replay", &["checkpoint/replay.safetensors"], read_replay),
        run_file_target(
            "run-folder",
            &[
                "metrics.csv",
                "done.json",
                "final_eval.csv",
                "final_eval.json",
                "config.toml",
            ],
            read_run_folder,
        ),
        manifest_target(),
    ]
}

/// Inputs per target in CI.
fn ci_inputs(name: &str) -> u64 {
    match name {
        // Each input builds an arm with convex hulls.
        "urdf" => 60,
        "mesh" | "checkpoint" | "replay" => 200,
        _ => 400,
    }
}

#[test]
fn every_reader_survives_mutated_input() {
    let mut failures = Vec::new();
    for t in targets() {
        let (n, f) = fuzz(&t, 28, ci_inputs(t.name), None);
        println!("fuzz {}: {n} inputs, {} failures", t.name, f.len());
        failures.extend(f);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
#[ignore = "the long fuzz runs: BRICKGRASP_FUZZ_SECONDS, BRICKGRASP_FUZZ_TARGETS"]
fn fuzz_for_a_while() {
    let seconds: u64 = std::env::var("BRICKGRASP_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(600);
    let wanted = std::env::var("BRICKGRASP_FUZZ_TARGETS").unwrap_or_default();
    let seed: u64 = std::env::var("BRICKGRASP_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| epoch().elapsed().as_nanos() as u64 ^ u64::from(std::process::id()));
    let mut failures = Vec::new();
    for t in targets() {
        if !wanted.is_empty() && !wanted.split(',').any(|w| w == t.name) {
            continue;
        }
        let t0 = Instant::now();
        let (n, f) = fuzz(&t, seed, 0, Some(t0 + Duration::from_secs(seconds)));
        let s = t0.elapsed().as_secs_f64();
        println!(
            "fuzz {} (seed {seed}): {n} inputs in {s:.0} s ({:.1}/s), {} failures",
            t.name,
            n as f64 / s,
            f.len()
        );
        failures.extend(f);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Run `read` on the fuzz finding `name` (tests/fixtures/fuzz/) and check it gives an
/// error on one line.
fn finding_is_a_one_line_error(name: &str, read: impl Fn(&Path) -> brickgrasp::Result<()>) {
    let path = root().join("tests/fixtures/fuzz").join(name);
    let msg = read(&path).expect_err(name).to_string();
    assert!(!msg.contains('\n'), "{name}: {msg}");
}

#[test]
fn regression_fuzz_findings_are_one_line_errors_not_panics() {
    // The mesh reader (mesh-loader's COLLADA module) panicked on these.
    for name in [
        "collada-index-out-of-bounds.dae",
        "collada-no-entry-for-key.dae",
        "collada-not-yet-implemented.dae",
        "collada-index-65536.dae",
    ] {
        finding_is_a_one_line_error(name, |p| {
            brickgrasp::robot::mesh::read_mesh(p)
                .map(|_| ())
                .map_err(|reason| brickgrasp::Error::InvalidArgument {
                    name: "mesh",
                    reason,
                })
        });
    }
    // Errors that quoted the damaged input, line breaks and all.
    finding_is_a_one_line_error("config-multi-line-error.toml", |p| {
        let text = std::fs::read_to_string(p).expect("read");
        brickgrasp::config::Config::from_toml_str(&text, "fuzz.toml").map(|_| ())
    });
    finding_is_a_one_line_error("urdf-multi-line-error.urdf", |p| {
        let text = String::from_utf8_lossy(&std::fs::read(p).expect("read")).into_owned();
        brickgrasp::robot::Robot::from_urdf_str(&text, "tcp").map(|_| ())
    });
    // A mesh path with a line break, quoted by the mesh resolver's error (the long urdf
    // run after the first fixes: 22 such inputs in 10 minutes).
    finding_is_a_one_line_error("urdf-mesh-path-line-break.urdf", |p| {
        let text = String::from_utf8_lossy(&std::fs::read(p).expect("read")).into_owned();
        brickgrasp::robot::Robot::from_urdf_str_with(
            &text,
            "tcp",
            toy_mesh_paths(),
            brickgrasp::config::MeshCollision::ConvexHull,
        )
        .map(|_| ())
    });
    finding_is_a_one_line_error("manifest-multi-line-error.json", |p| {
        let dir = tempfile::tempdir().expect("tmp");
        std::fs::copy(p, dir.path().join("manifest.json")).expect("copy");
        brickgrasp::experiment::Manifest::read(dir.path()).map(|_| ())
    });
    finding_is_a_one_line_error("checkpoint-multi-line-error.meta.json", |p| {
        let dir = tempfile::tempdir().expect("tmp");
        copy_run(point_run(), dir.path());
        std::fs::copy(p, dir.path().join("checkpoint/meta.json")).expect("copy");
        brickgrasp::train::load_policy(dir.path()).map(|_| ())
    });
}
