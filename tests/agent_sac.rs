//! Agent-level tests: TD target, temperature, policy density, determinism, value
//! network, config, checkpoints.

use brickgrasp::agent::checkpoint::state_tensors;
use brickgrasp::agent::{bench, AgentConfig, Algo, Normalizer, Reducer, ReplayBuffer, Sac};
use brickgrasp::config::{Config, TaskKind};
use brickgrasp::env::VecStep;
use brickgrasp::run_dir;
use brickgrasp::train::{load_policy, state, Checkpoint, Counters};
use candle_core::{Device, Tensor};

fn small(algo: Algo) -> AgentConfig {
    AgentConfig {
        hidden: vec![32, 32],
        batch_size: 32,
        ..AgentConfig::for_algo(algo)
    }
}

fn col(t: &Tensor) -> Vec<f32> {
    t.flatten_all().expect("flatten").to_vec1().expect("vec")
}

#[test]
fn replay_bootstraps_through_truncation_but_not_termination() {
    // World 0 terminates, world 1 times out, world 2 goes on. Rewards tag the world.
    let step = VecStep {
        obs: vec![100.0, 101.0, 102.0], // post-reset observations: must not be stored
        next_obs: vec![10.0, 11.0, 102.0], // true final observations
        rewards: vec![0.0, 1.0, 2.0],
        terminated: vec![true, false, false],
        truncated: vec![false, true, false],
        ..VecStep::default()
    };
    let mut rb = ReplayBuffer::new(10, 1, 1);
    rb.push_step(&[0.0, 1.0, 2.0], &[0.5, 0.5, 0.5], &step)
        .expect("push");
    let sac = Sac::new(&small(Algo::Sac), 1, 1, 0).expect("sac");
    let mut rng = brickgrasp::seed::rng(0, "test", 0);
    let batch = rb
        .sample(&mut rng, 64, &Normalizer::new(1, None))
        .expect("sample");
    let next_value = Tensor::full(2.0f32, (64, 1), &Device::Cpu).expect("v");
    let y = col(&sac.td_target(&batch, &next_value).expect("target"));
    let (r, nd, next) = (
        col(&batch.rewards),
        col(&batch.not_done),
        col(&batch.next_obs),
    );
    let mut seen = [false; 3];
    for k in 0..64 {
        let w = r[k] as usize;
        seen[w] = true;
        assert_eq!(nd[k], if w == 0 { 0.0 } else { 1.0 }, "world {w}");
        assert_eq!(next[k], [10.0, 11.0, 102.0][w]);
        let expect = r[k] + if w == 0 { 0.0 } else { 0.99 * 2.0 };
        assert!(
            (y[k] - expect).abs() < 1e-6,
            "world {w}: {} vs {expect}",
            y[k]
        );
    }
    assert_eq!(seen, [true; 3]);
}

fn one_update(cfg: &AgentConfig) -> (Sac, f64) {
    let (mut sac, mut rb, norm) = bench::setup(cfg, 4, 2, 500).expect("setup");
    let before = sac.log_alpha;
    let batch = rb
        .sample(&mut sac.rng, cfg.batch_size, &norm)
        .expect("sample");
    sac.update(&batch, 1e-2).expect("update");
    (sac, before)
}

#[test]
fn temperature_rises_when_entropy_is_below_target_and_falls_above() {
    // The entropy of a 2-D tanh-Gaussian is below +50 and above -50 nats.
    let (hi, before) = one_update(&AgentConfig {
        target_entropy: Some(50.0),
        ..small(Algo::Sac)
    });
    assert!(hi.log_alpha > before, "{} !> {before}", hi.log_alpha);
    let (lo, before) = one_update(&AgentConfig {
        target_entropy: Some(-50.0),
        ..small(Algo::Sac)
    });
    assert!(lo.log_alpha < before, "{} !< {before}", lo.log_alpha);
}

#[test]
fn sampled_log_probability_matches_the_squashed_gaussian_density() {
    let sac = Sac::new(&small(Algo::Sac), 3, 1, 5).expect("sac");
    let obs = Tensor::new(&[[0.3f32, -0.2, 0.9], [1.0, 0.0, -1.0]], &Device::Cpu).expect("obs");
    let eps = Tensor::new(&[[0.7f32], [-1.3]], &Device::Cpu).expect("eps");
    let (a, logp) = sac
        .actor
        .sample(&obs, &eps, brickgrasp::agent::nets::Grad::Frozen)
        .expect("sample");
    let (mean, log_std) = sac
        .actor
        .forward(&obs, brickgrasp::agent::nets::Grad::Frozen)
        .expect("forward");
    let (a, logp, mean, log_std, eps) = (col(&a), col(&logp), col(&mean), col(&log_std), col(&eps));
    for k in 0..2 {
        let (mu, ls) = (f64::from(mean[k]), f64::from(log_std[k]));
        let u = mu + ls.exp() * f64::from(eps[k]);
        let gauss =
            -0.5 * ((u - mu) / ls.exp()).powi(2) - ls - 0.5 * (2.0 * std::f64::consts::PI).ln();
        let expect = gauss - (1.0 - u.tanh().powi(2) + 1e-6).ln();
        assert!((f64::from(a[k]) - u.tanh()).abs() < 1e-6);
        assert!(
            (f64::from(logp[k]) - expect).abs() < 1e-4,
            "{} vs {expect}",
            logp[k]
        );
    }
}

fn losses(cfg: &AgentConfig, n: usize) -> Vec<[u32; 3]> {
    let (mut sac, mut rb, norm) = bench::setup(cfg, 4, 2, 1000).expect("setup");
    (0..n)
        .map(|_| {
            let b = rb
                .sample(&mut sac.rng, cfg.batch_size, &norm)
                .expect("sample");
            let s = sac.update(&b, 3e-3).expect("update");
            [
                s.actor_loss.to_bits(),
                s.qf_loss.to_bits(),
                s.alpha.to_bits(),
            ]
        })
        .collect()
}

#[test]
fn same_seed_gives_bitwise_identical_losses() {
    for algo in Algo::ALL {
        let cfg = small(algo);
        let a = losses(&cfg, 5);
        assert_eq!(a, losses(&cfg, 5), "{}", algo.name());
        // And the updates do something: the critic loss changes from update to update.
        assert_ne!(a[0][1], a[4][1]);
    }
}

#[test]
fn value_network_variant_trains_v_and_moves_its_target_by_tau() {
    let cfg = AgentConfig {
        value_network: true,
        ..small(Algo::SacMedian)
    };
    let (mut sac, mut rb, norm) = bench::setup(&cfg, 4, 2, 500).expect("setup");
    assert!(sac.critics_target.is_none());
    let v = sac.value.as_ref().expect("value nets");
    let w = |t: &candle_core::Var| col(t.as_tensor());
    let (online0, target0) = (w(&v.online.layers[0].weight), w(&v.target.layers[0].weight));
    assert_eq!(online0, target0, "target V starts as a copy");
    let b = rb
        .sample(&mut sac.rng, cfg.batch_size, &norm)
        .expect("sample");
    let stats = sac.update(&b, 1e-2).expect("update");
    assert!(stats.vf_loss.is_some_and(f32::is_finite));
    let v = sac.value.as_ref().expect("value nets");
    let (online1, target1) = (w(&v.online.layers[0].weight), w(&v.target.layers[0].weight));
    assert_ne!(online0, online1);
    for i in 0..online1.len() {
        let expect = 0.005 * online1[i] + 0.995 * target0[i];
        assert!((target1[i] - expect).abs() < 1e-6);
    }
}

#[test]
fn presets_and_overrides_resolve_from_toml() {
    let cfg = Config::from_toml_str("[agent]\nalgo = \"sac-median\"\n", "t").expect("parse");
    assert_eq!(cfg.agent.n_critics(), 5);
    assert_eq!(cfg.agent.target_reducer(), Reducer::Median);
    assert_eq!(cfg.agent.actor_loss_reducer(), Reducer::Median);
    let cfg = Config::from_toml_str(
        "[agent]\nalgo = \"sac-mean\"\ncritics = 3\nactor_reducer = \"min\"\n",
        "t",
    )
    .expect("parse");
    assert_eq!(cfg.agent.n_critics(), 3);
    assert_eq!(cfg.agent.target_reducer(), Reducer::Mean);
    assert_eq!(cfg.agent.actor_loss_reducer(), Reducer::Min);
    let d = Config::default();
    assert_eq!(
        (d.agent.n_critics(), d.agent.target_reducer()),
        (2, Reducer::Min)
    );
    assert_eq!(d.agent.hidden, vec![256, 256]);
    assert_eq!((d.agent.lr_start, d.agent.lr_end), (8e-4, 3e-4));
    assert_eq!(d.train.eval_every_episodes, 25);
    for (text, key) in [
        ("[agent]\ncritic = 3\n", "critic"),
        ("[agent]\ncritics = 0\n", "agent.critics"),
        ("[agent]\ngamma = 1.5\n", "agent.gamma"),
        ("[agent]\nhidden = []\n", "agent.hidden"),
        ("[agent]\nteacher_weight = -1.0\n", "agent.teacher_weight"),
        ("[agent]\nbc_weight = inf\n", "agent.bc_weight"),
        ("[agent]\nalgo = \"td3\"\n", "td3"),
        ("[train]\nepisodes = 0\nminutes = 0.0\n", "train.episodes"),
        ("[train]\nminutes = -1.0\n", "train.minutes"),
        (
            "[agent]\ntarget_entropy_per_dim = nan\n",
            "agent.target_entropy_per_dim",
        ),
        (
            "[train]\nupdates_per_step = -1.0\n",
            "train.updates_per_step",
        ),
    ] {
        let err = Config::from_toml_str(text, "t.toml").expect_err(text);
        assert!(err.to_string().contains(key), "{text}: {err}");
    }
    let resolved =
        Config::from_toml_str(&Config::default().to_toml().expect("toml"), "t").expect("again");
    // The saved text has the derived values written out (the camera pose).
    assert_eq!(resolved, Config::default().resolved());
    assert_eq!(resolved.difference(&Config::default()), None);
}

fn trained(cfg: &AgentConfig, updates: usize) -> (Sac, Normalizer) {
    let (mut sac, mut rb, mut norm) = bench::setup(cfg, 4, 2, 500).expect("setup");
    norm.update(&[0.5, -1.0, 2.0, 0.0, 1.5, 1.0, -2.0, 4.0])
        .expect("norm");
    for _ in 0..updates {
        let b = rb
            .sample(&mut sac.rng, cfg.batch_size, &norm)
            .expect("sample");
        sac.update(&b, 1e-3).expect("update");
    }
    (sac, norm)
}

fn save(dir: &std::path::Path, cfg: &AgentConfig, sac: &Sac, norm: &Normalizer) {
    // These toy agents are not sized for an arm: save them as the point task's.
    let mut config = Config {
        agent: cfg.resolved(),
        ..Config::default()
    };
    config.task.kind = TaskKind::Point;
    let counters = Counters {
        episodes: 7,
        env_steps: 123,
        updates: sac.updates,
        ..Counters::default()
    };
    state::save(dir, sac, norm, &config, counters, &Default::default()).expect("save");
}

#[test]
fn checkpoint_round_trip_restores_every_tensor_and_the_rng() {
    for value_network in [false, true] {
        let cfg = AgentConfig {
            value_network,
            ..small(Algo::SacMean)
        };
        let dir = tempfile::tempdir().expect("tmp");
        let (mut sac, norm) = trained(&cfg, 3);
        save(dir.path(), &cfg, &sac, &norm);
        let ck = Checkpoint::load(dir.path()).expect("load");
        let mut back = ck.agent().expect("agent");
        let (a, b) = (
            state_tensors(&sac, &norm).expect("state"),
            state_tensors(&back, &ck.normalizer().expect("norm")).expect("state"),
        );
        assert_eq!(a.len(), b.len());
        let names: Vec<&str> = a.iter().map(|(n, _)| n.as_str()).collect();
        let must = if value_network {
            [
                "value_target.l0.weight",
                "optim.value.v.value.l2.bias",
                "optim.critic.m.critic.4.l0.weight",
            ]
        } else {
            [
                "critic_target.4.l2.weight",
                "optim.critic.m.critic.4.l0.weight",
                "optim.actor.v.actor.mean.bias",
            ]
        };
        for m in must.iter().chain(&[
            "log_alpha",
            "optim.alpha.m",
            "normalizer.var",
            "actor.log_std.weight",
        ]) {
            assert!(names.contains(m), "{m} missing from {names:?}");
        }
        for ((na, ta), (nb, tb)) in a.iter().zip(&b) {
            assert_eq!(na, nb);
            assert_eq!(ta.dims(), tb.dims(), "{na}");
            let (va, vb): (Vec<f64>, Vec<f64>) = (col64(ta), col64(tb));
            assert_eq!(va, vb, "{na}");
        }
        assert_eq!(back.updates, sac.updates);
        assert_eq!(back.critic_opt.steps(), 3);
        // Same RNG position: the next sampled actions agree.
        assert_eq!(sac.random_actions(3), back.random_actions(3));
        // Moments are non-trivial (the round trip compares real state).
        let m = a
            .iter()
            .find(|(n, _)| n == "optim.critic.v.critic.0.l0.weight")
            .expect("moment");
        assert!(col64(&m.1).iter().any(|&x| x > 0.0));
    }
}

fn col64(t: &Tensor) -> Vec<f64> {
    t.flatten_all()
        .expect("flat")
        .to_dtype(candle_core::DType::F64)
        .expect("f64")
        .to_vec1()
        .expect("vec")
}

#[test]
fn loaded_policy_acts_like_the_agent_on_raw_observations() {
    // The actor itself (no average: with one, the run's policy is the average, checked in
    // agent_train's reload test).
    let cfg = AgentConfig {
        actor_average_rate: 0.0,
        ..small(Algo::Sac)
    };
    let dir = tempfile::tempdir().expect("tmp");
    let (mut sac, norm) = trained(&cfg, 2);
    save(dir.path(), &cfg, &sac, &norm);
    let (loaded_cfg, mut policy) = load_policy(dir.path()).expect("policy");
    assert_eq!(loaded_cfg.agent.n_critics(), 2);
    let raw = [0.3f32, -0.5, 2.0, 1.0, 9.0, -9.0, 0.0, 0.1];
    let mut x = raw.to_vec();
    norm.normalize_in_place(&mut x);
    let expect = sac.act(&x, 2, true).expect("act");
    assert_eq!(policy.act(&raw, 2, true).expect("act"), expect);
    assert!(policy.act(&raw[..3], 1, true).is_err());
}

#[test]
fn missing_or_corrupt_checkpoints_give_clear_errors() {
    let dir = tempfile::tempdir().expect("tmp");
    let msg = |r: Result<(Config, Box<dyn brickgrasp::policy::Policy>), brickgrasp::Error>| match r
    {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    };
    let e = msg(load_policy(&dir.path().join("nope")));
    assert!(e.contains("no such run folder"), "{e}");
    let e = msg(load_policy(dir.path()));
    assert!(e.contains("missing"), "{e}");

    let cfg = small(Algo::Sac);
    let (sac, norm) = trained(&cfg, 1);
    save(dir.path(), &cfg, &sac, &norm);
    let ck = dir.path().join(run_dir::CHECKPOINT_DIR);
    let tensors = std::fs::read(ck.join(run_dir::CHECKPOINT_TENSORS)).expect("read");
    let meta = std::fs::read_to_string(ck.join(run_dir::CHECKPOINT_META)).expect("read");

    std::fs::write(
        ck.join(run_dir::CHECKPOINT_TENSORS),
        &tensors[..tensors.len() / 2],
    )
    .expect("write");
    let e = msg(load_policy(dir.path()));
    assert!(e.contains("agent.safetensors"), "{e}");
    std::fs::write(ck.join(run_dir::CHECKPOINT_TENSORS), b"garbage").expect("write");
    let e = msg(load_policy(dir.path()));
    assert!(e.contains("not a valid safetensors file"), "{e}");
    // A NaN written into an actor weight: it used to evaluate and render as a policy
    // that merely failed.
    let n = u64::from_le_bytes(tensors[..8].try_into().expect("8 bytes")) as usize;
    let header: serde_json::Value = serde_json::from_slice(&tensors[8..8 + n]).expect("header");
    let (name, at) = header
        .as_object()
        .expect("header object")
        .iter()
        .find_map(|(k, v)| {
            (k.starts_with("actor.") && v["dtype"] == "F32").then(|| {
                (
                    k.clone(),
                    v["data_offsets"][0].as_u64().expect("offset") as usize,
                )
            })
        })
        .expect("an actor weight");
    let mut damaged = tensors.clone();
    damaged[8 + n + at..8 + n + at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(ck.join(run_dir::CHECKPOINT_TENSORS), &damaged).expect("write");
    let e = msg(load_policy(dir.path()));
    assert!(e.contains(&format!("tensor `{name}` holds NaN")), "{e}");
    std::fs::write(ck.join(run_dir::CHECKPOINT_TENSORS), &tensors).expect("write");

    let updates = format!("\"updates\": {}", sac.updates);
    std::fs::write(
        ck.join(run_dir::CHECKPOINT_META),
        meta.replace(&updates, "\"updates\": 999"),
    )
    .expect("write");
    let e = msg(load_policy(dir.path()));
    assert!(e.contains("different saves"), "{e}");
    std::fs::write(ck.join(run_dir::CHECKPOINT_META), "{ not json").expect("write");
    let e = msg(load_policy(dir.path()));
    assert!(
        e.contains("meta.json") && e.contains("not a valid checkpoint meta"),
        "{e}"
    );
    std::fs::write(
        ck.join(run_dir::CHECKPOINT_META),
        meta.replace("\"format_version\": 1", "\"format_version\": 99"),
    )
    .expect("write");
    let e = msg(load_policy(dir.path()));
    assert!(e.contains("format version 99"), "{e}");
    std::fs::write(ck.join(run_dir::CHECKPOINT_META), &meta).expect("write");
    assert!(load_policy(dir.path()).is_ok());
}

#[test]
fn an_agent_embedded_in_a_larger_task_acts_and_values_as_its_source() {
    // `train --init-from`: a reach agent (obs 5, act 2 here) starts a pick-like agent
    // whose observation and action extend it (obs 8, act 3).
    use brickgrasp::agent::checkpoint::AgentTensors;
    use brickgrasp::agent::nets::Grad;
    use brickgrasp::agent::transfer::{embed, SourceDims};
    for algo in [Algo::Sac, Algo::SacMedian] {
        let cfg = small(algo);
        let src = Sac::new(&cfg, 5, 2, 3).expect("source");
        let mut src_norm = Normalizer::new(5, Some(10.0));
        src_norm.mean = vec![0.1, 0.2, 0.3, 0.4, 0.5];
        src_norm.var = vec![2.0; 5];
        src_norm.count = 77.0;
        let stored = AgentTensors {
            path: "source".into(),
            header: Default::default(),
            tensors: state_tensors(&src, &src_norm)
                .expect("tensors")
                .into_iter()
                .collect(),
        };
        let dst = Sac::new(&cfg, 8, 3, 9).expect("target");
        let mut norm = Normalizer::new(8, Some(10.0));
        embed(&dst, &mut norm, &stored, SourceDims { obs: 5, act: 2 }).expect("embed");
        assert_eq!(&norm.mean[..5], &src_norm.mean[..]);
        assert_eq!(&norm.mean[5..], &[0.0; 3]);
        assert_eq!(norm.count, 77.0);
        let obs = [0.3f32, -0.2, 0.9, 1.0, -0.5];
        let extra = [0.7f32, -1.1, 0.4];
        let small_obs = Tensor::new(&[obs], &Device::Cpu).expect("obs");
        let big: Vec<f32> = obs.iter().chain(&extra).copied().collect();
        let big_obs = Tensor::new(big.as_slice(), &Device::Cpu)
            .and_then(|t| t.reshape((1, 8)))
            .expect("obs");
        let (m0, s0) = src
            .actor
            .forward(&small_obs, Grad::Frozen)
            .expect("source actor");
        let (m1, s1) = dst.actor.forward(&big_obs, Grad::Frozen).expect("actor");
        let (m0, s0, m1, s1) = (col(&m0), col(&s0), col(&m1), col(&s1));
        for k in 0..2 {
            assert!((m0[k] - m1[k]).abs() < 1e-6, "mean {k}: {m0:?} vs {m1:?}");
            assert!((s0[k] - s1[k]).abs() < 1e-6, "log std {k}");
        }
        assert_eq!(m1[2], 0.0, "the new action starts at zero");
        let act = [0.2f32, -0.6];
        let sa0: Vec<f32> = obs.iter().chain(&act).copied().collect();
        let sa1: Vec<f32> = big.iter().chain(&act).chain(&[0.9f32]).copied().collect();
        let q = |sac: &Sac, sa: &[f32]| {
            let t = Tensor::new(sa, &Device::Cpu)
                .and_then(|t| t.reshape((1, sa.len())))
                .expect("sa");
            col(&sac.critics.forward(&t, Grad::Frozen).expect("q"))
        };
        let (q0, q1) = (q(&src, &sa0), q(&dst, &sa1));
        assert_eq!(q0.len(), q1.len());
        for (a, b) in q0.iter().zip(&q1) {
            assert!((a - b).abs() < 1e-5, "{q0:?} vs {q1:?}");
        }
        // A larger agent does not fit a smaller one; other widths are refused by name.
        let err = embed(
            &src,
            &mut src_norm.clone(),
            &stored,
            SourceDims { obs: 8, act: 3 },
        )
        .expect_err("larger");
        assert!(
            err.to_string().contains("only a smaller task's agent"),
            "{err}"
        );
        let wide = Sac::new(
            &AgentConfig {
                hidden: vec![16, 16],
                ..cfg.clone()
            },
            8,
            3,
            9,
        )
        .expect("wide");
        let err = embed(
            &wide,
            &mut Normalizer::new(8, None),
            &stored,
            SourceDims { obs: 5, act: 2 },
        )
        .expect_err("hidden");
        assert!(err.to_string().contains("the networks differ"), "{err}");
    }
}
