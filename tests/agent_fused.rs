//! The fused update against the autograd reference, and its independence of the thread
//! count.

use brickgrasp::agent::checkpoint::state_tensors;
use brickgrasp::agent::{bench, AgentConfig, Algo, Normalizer, Reducer, ReplayBuffer, Sac};
use brickgrasp::config::TeacherAction;

fn small(algo: Algo) -> AgentConfig {
    AgentConfig {
        hidden: vec![32, 24],
        batch_size: 40,
        // A large epsilon keeps Adam's step linear in the gradient, so rounding-level
        // differences of the two implementations stay rounding-level in the weights
        // (with 1e-8, a gradient that is zero up to rounding takes a full-size step of
        // either sign).
        adam_eps: 1e-2,
        ..AgentConfig::for_algo(algo)
    }
}

/// Every f32 network tensor of an agent, by name.
type Params = Vec<(String, Vec<f32>)>;

fn params(sac: &Sac, norm: &Normalizer) -> Params {
    state_tensors(sac, norm)
        .expect("state")
        .into_iter()
        .filter(|(n, t)| !n.starts_with("optim.") && t.dtype() == candle_core::DType::F32)
        .map(|(n, t)| (n, t.flatten_all().expect("flat").to_vec1().expect("vec")))
        .collect()
}

fn run(cfg: &AgentConfig, updates: usize, fused: bool, threads: usize) -> (Vec<[f32; 4]>, Params) {
    let (mut sac, mut rb, norm): (Sac, ReplayBuffer, Normalizer) =
        bench::setup(cfg, 5, 3, 600).expect("setup");
    sac.set_threads(threads).expect("threads");
    let mut stats = Vec::new();
    for _ in 0..updates {
        let b = rb
            .sample(&mut sac.rng, cfg.batch_size, &norm)
            .expect("sample");
        let s = if fused {
            sac.update(&b, 3e-3)
        } else {
            sac.update_autograd(&b, 3e-3)
        }
        .expect("update");
        stats.push([s.actor_loss, s.qf_loss, s.alpha, s.vf_loss.unwrap_or(0.0)]);
    }
    (stats, params(&sac, &norm))
}

fn configs() -> Vec<(String, AgentConfig)> {
    let mut v: Vec<(String, AgentConfig)> = Algo::ALL
        .iter()
        .map(|&a| (a.name().to_string(), small(a)))
        .collect();
    v.push((
        "4 critics, median target, min actor".into(),
        AgentConfig {
            critics: Some(4),
            reducer: Some(Reducer::Median),
            actor_reducer: Some(Reducer::Min),
            ..small(Algo::Sac)
        },
    ));
    v.push((
        "one critic, one hidden layer".into(),
        AgentConfig {
            critics: Some(1),
            hidden: vec![48],
            ..small(Algo::SacMedian)
        },
    ));
    v.push((
        "averaged actor".into(),
        AgentConfig {
            actor_average_rate: 0.2,
            ..small(Algo::Sac)
        },
    ));
    v.push((
        "critic layer norm".into(),
        AgentConfig {
            critic_layer_norm: true,
            ..small(Algo::Sac)
        },
    ));
    v.push((
        "critic layer norm, value network, 5 critics".into(),
        AgentConfig {
            critic_layer_norm: true,
            value_network: true,
            hidden: vec![16, 20, 12],
            ..small(Algo::SacMedian)
        },
    ));
    v.push((
        "Q-filtered behaviour cloning".into(),
        AgentConfig {
            bc_weight: 0.5,
            ..small(Algo::Sac)
        },
    ));
    v.push((
        "Q-filtered behaviour cloning, 5 critics, median".into(),
        AgentConfig {
            bc_weight: 2.0,
            ..small(Algo::SacMedian)
        },
    ));
    v.push((
        "teacher imitation".into(),
        AgentConfig {
            teacher_weight: 1.5,
            ..small(Algo::Sac)
        },
    ));
    v.push((
        "teacher imitation on the sampled action".into(),
        AgentConfig {
            teacher_weight: 1.5,
            teacher_action: TeacherAction::Sample,
            ..small(Algo::Sac)
        },
    ));
    v.push((
        "teacher imitation and Q-filtered behaviour cloning, 5 critics, mean".into(),
        AgentConfig {
            teacher_weight: 0.7,
            bc_weight: 2.0,
            ..small(Algo::SacMean)
        },
    ));
    v.push((
        "value network, 3 hidden layers".into(),
        AgentConfig {
            value_network: true,
            hidden: vec![16, 20, 12],
            ..small(Algo::SacMean)
        },
    ));
    v
}

#[test]
fn fused_update_matches_the_autograd_reference() {
    for (name, cfg) in configs() {
        let (sa, pa) = run(&cfg, 4, true, 1);
        let (sb, pb) = run(&cfg, 4, false, 1);
        for (k, (a, b)) in sa.iter().zip(&sb).enumerate() {
            for j in 0..4 {
                let tol = 1e-4 * (1.0 + b[j].abs());
                assert!(
                    (a[j] - b[j]).abs() <= tol,
                    "{name}: update {k} stat {j}: fused {} vs autograd {}",
                    a[j],
                    b[j]
                );
            }
        }
        assert_eq!(pa.len(), pb.len());
        let mut moved = 0usize;
        for ((na, va), (nb, vb)) in pa.iter().zip(&pb) {
            assert_eq!(na, nb);
            for (x, y) in va.iter().zip(vb) {
                assert!(
                    (x - y).abs() <= 2e-6 * (1.0 + y.abs()),
                    "{name}: {na}: fused {x} vs autograd {y}"
                );
            }
            moved += va.len();
        }
        assert!(moved > 1000, "{name}: {moved} parameters compared");
    }
}

#[test]
fn fused_update_moves_the_weights_like_a_learning_step() {
    // Guard against a test that passes because neither implementation changes anything.
    let cfg = small(Algo::SacMedian);
    let (_, before) = run(&cfg, 0, true, 1);
    let (_, after) = run(&cfg, 2, true, 1);
    for ((name, a), (_, b)) in before.iter().zip(&after) {
        if name.starts_with("actor.") || name.starts_with("critic.") {
            let changed = a.iter().zip(b).filter(|(x, y)| x != y).count();
            assert!(
                changed * 2 > a.len(),
                "{name}: only {changed} of {} moved",
                a.len()
            );
        }
    }
}

#[test]
fn fused_update_is_bitwise_the_same_on_one_and_three_threads() {
    for (name, cfg) in configs() {
        let (s1, p1) = run(&cfg, 3, true, 1);
        let (s3, p3) = run(&cfg, 3, true, 3);
        assert_eq!(s1, s3, "{name}");
        assert_eq!(p1, p3, "{name}");
    }
}

/// The tensors of `p` under `prefix`, by the rest of their name.
fn under(p: &Params, prefix: &str) -> Vec<(String, Vec<f32>)> {
    p.iter()
        .filter_map(|(n, v)| {
            n.strip_prefix(prefix)
                .map(|rest| (rest.to_string(), v.clone()))
        })
        .collect()
}

#[test]
fn the_averaged_actor_follows_the_actor_at_its_rate_and_never_feeds_back() {
    let rate = 0.25;
    let cfg = AgentConfig {
        actor_average_rate: rate,
        ..small(Algo::Sac)
    };
    let (_, start) = run(&cfg, 0, true, 1);
    let (_, after) = run(&cfg, 1, true, 1);
    let (actor0, average0) = (under(&start, "actor."), under(&start, "actor_average."));
    let (actor1, average1) = (under(&after, "actor."), under(&after, "actor_average."));
    assert!(!average0.is_empty());
    assert_eq!(actor0, average0, "the average starts as the actor");
    let mut moved = 0;
    for (((name, v0), (_, v1)), (_, m1)) in actor0.iter().zip(&actor1).zip(&average1) {
        for ((x0, x1), m) in v0.iter().zip(v1).zip(m1) {
            let expected = x0 + rate as f32 * (x1 - x0);
            assert!((m - expected).abs() <= 1e-6, "{name}: {m} vs {expected}");
            moved += usize::from(x1 != x0);
        }
    }
    assert!(moved > 100, "only {moved} actor weights moved");
    // Training itself does not see the average: the actor and critics after three
    // updates are those of an agent without one.
    let (stats_avg, with) = run(&cfg, 3, true, 1);
    let plain = AgentConfig {
        actor_average_rate: 0.0,
        ..small(Algo::Sac)
    };
    let (stats_plain, without) = run(&plain, 3, true, 1);
    assert_eq!(stats_avg, stats_plain);
    let trained = |p: &Params| -> Params {
        p.iter()
            .filter(|(n, _)| !n.starts_with("actor_average."))
            .cloned()
            .collect()
    };
    assert_eq!(trained(&with), trained(&without));
}

#[test]
fn imitation_terms_change_only_the_actor_s_step() {
    // Guard against a term that is computed but never reaches the weights, or that
    // leaks into the critics (each is a term of the actor's loss alone).
    let off = small(Algo::Sac);
    let terms = [
        (
            "Q-filtered behaviour cloning",
            AgentConfig {
                bc_weight: 5.0,
                ..off.clone()
            },
        ),
        (
            "teacher imitation",
            AgentConfig {
                teacher_weight: 5.0,
                ..off.clone()
            },
        ),
        (
            "teacher imitation on the sampled action",
            AgentConfig {
                teacher_weight: 5.0,
                teacher_action: TeacherAction::Sample,
                ..off.clone()
            },
        ),
    ];
    let (s_off, p_off) = run(&off, 1, true, 1);
    for (term, on) in terms {
        let (s_on, p_on) = run(&on, 1, true, 1);
        assert!(
            s_on[0][0] > s_off[0][0],
            "{term}: the term adds to the actor's loss"
        );
        assert_eq!(
            s_on[0][1], s_off[0][1],
            "{term}: the critics' loss is the same"
        );
        for ((name, a), (_, b)) in p_off.iter().zip(&p_on) {
            let changed = a.iter().zip(b).filter(|(x, y)| x != y).count();
            // The deterministic action's term reaches every actor weight but the
            // log-std head's: it leaves the policy's spread to the entropy bonus.
            let spread_only = on.teacher_weight > 0.0
                && on.teacher_action == TeacherAction::Mean
                && name.starts_with("actor.log_std");
            if spread_only {
                assert_eq!(
                    changed, 0,
                    "{term}: {name}: the term moved the spread's head"
                );
            } else if name.starts_with("actor.") {
                assert!(changed > 0, "{term}: {name}: the term moved no weight");
            } else if name.starts_with("critic.") {
                assert_eq!(changed, 0, "{term}: {name}: the term moved a critic weight");
            }
        }
    }
}

#[test]
fn teacher_imitation_pulls_the_actor_to_the_teacher_s_actions() {
    // The same updates on the same labelled batch, with and without the teacher's term:
    // with it the actor's actions must end much nearer the labels.
    let distance_after = |teacher_weight: f64| -> f32 {
        let cfg = AgentConfig {
            teacher_weight,
            // Adam's usual epsilon (`small`'s 1e-2 slows every step down), and the low
            // temperature of a trained agent, whose entropy bonus no longer spreads the
            // sampled actions the term is computed on.
            adam_eps: 1e-8,
            init_alpha: 0.01,
            ..small(Algo::Sac)
        };
        let labelled = AgentConfig {
            teacher_weight: 1.0,
            ..cfg.clone()
        };
        let (mut sac, _, norm) = bench::setup(&cfg, 5, 3, 600).expect("setup");
        let (_, mut rb, _) = bench::setup(&labelled, 5, 3, 600).expect("setup");
        let batch = rb.sample(&mut sac.rng, 32, &norm).expect("sample");
        for _ in 0..150 {
            sac.update(&batch, 3e-3).expect("update");
        }
        let obs: Vec<f32> = batch
            .obs
            .flatten_all()
            .expect("flat")
            .to_vec1()
            .expect("vec");
        let acts = sac.act(&obs, 32, true).expect("act");
        let teacher = batch
            .teacher
            .as_ref()
            .expect("a labelled buffer's batch has labels");
        let labels: Vec<f32> = teacher.flatten_all().expect("flat").to_vec1().expect("vec");
        acts.iter()
            .zip(&labels)
            .map(|(a, t)| (a - t).powi(2))
            .sum::<f32>()
            / 32.0
    };
    let (without, with) = (distance_after(0.0), distance_after(20.0));
    assert!(
        with < 0.25 * without,
        "squared distance to the labels: {with} with the term, {without} without"
    );
}
