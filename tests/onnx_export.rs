//! `brickgrasp export`: the file parses back into the expected graph, and that graph,
//! evaluated by a small reference interpreter of its operators, gives the actions the
//! Rust policy gives (the onnxruntime side is tests/python/test_onnx_export.py).

mod common;

use brickgrasp::agent::ActorPolicy;
use brickgrasp::config::TaskConfig;
use brickgrasp::env::Env;
use brickgrasp::onnx::proto::{
    DimensionValue, GraphProto, ModelProto, TensorProto, ValueInfoProto, DATA_TYPE_DOUBLE,
    DATA_TYPE_FLOAT,
};
use brickgrasp::onnx::{self, ActionMap};
use brickgrasp::policy::Policy;
use prost::Message as _;
use std::collections::HashMap;
use std::path::Path;
use std::process::{Command, Output};

fn bin(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_brickgrasp"))
        .args(args)
        .output()
        .expect("run brickgrasp")
}

/// A small reach run in `dir/run` (a few hundred steps: updates ran, the normaliser
/// moved off its start).
fn train_reach(dir: &Path) -> std::path::PathBuf {
    let cfg = dir.join("small.toml");
    std::fs::write(
        &cfg,
        "[agent]\nhidden = [32, 24]\nbatch_size = 32\n[train]\nlearning_starts = 200\neval_every_episodes = 4\neval_episodes = 2\nfinal_eval_episodes = 2\n[task]\nmax_steps = 40\n",
    )
    .expect("write config");
    let run = dir.join("run");
    let o = bin(&[
        "train",
        "--config",
        &cfg.display().to_string(),
        "--out",
        &run.display().to_string(),
        "--steps",
        "600",
        "--worlds",
        "2",
        "--threads",
        "1",
    ]);
    common::success_stdout(&o);
    run
}

/// Observations of the run's own policy playing its task (resets included).
fn recorded_observations(run: &Path, n: usize) -> (Vec<f32>, usize) {
    let (cfg, mut policy) = ActorPolicy::from_run(run).expect("policy");
    let make = brickgrasp::task::env_factory(&cfg).expect("factory");
    let mut env = make(5).expect("env");
    let d = env.obs_dim();
    let mut obs = env.reset();
    let mut out = Vec::with_capacity(n * d);
    for _ in 0..n {
        out.extend_from_slice(&obs);
        let a = policy.act(&obs, 1, true).expect("act");
        let step = env.step(&a);
        obs = if step.terminated || step.truncated {
            env.reset()
        } else {
            step.obs
        };
    }
    (out, d)
}

/// A value of the reference interpreter: row-major data (f64, rounded to f32 where the
/// value's type is float) and its shape.
#[derive(Clone, Debug)]
struct Value {
    data: Vec<f64>,
    shape: Vec<usize>,
    double: bool,
}

impl Value {
    fn of(t: &TensorProto) -> Value {
        let shape = t.dims.iter().map(|&d| d as usize).collect();
        let (data, double) = match t.data_type {
            DATA_TYPE_FLOAT => (
                t.f32_values()
                    .expect("f32 data")
                    .into_iter()
                    .map(f64::from)
                    .collect(),
                false,
            ),
            DATA_TYPE_DOUBLE => (t.f64_values().expect("f64 data"), true),
            _ => (
                t.i64_values()
                    .expect("i64 data")
                    .into_iter()
                    .map(|v| v as f64)
                    .collect(),
                true,
            ),
        };
        Value {
            data,
            shape,
            double,
        }
    }

    fn rounded(mut self) -> Value {
        if !self.double {
            for v in &mut self.data {
                *v = f64::from(*v as f32);
            }
        }
        self
    }

    /// Element `(r, c)` under numpy broadcasting of this value to `[rows, cols]`.
    fn at(&self, r: usize, c: usize) -> f64 {
        match self.shape.as_slice() {
            [] => self.data[0],
            [n] => self.data[if *n == 1 { 0 } else { c }],
            [m, n] => {
                let rr = if *m == 1 { 0 } else { r };
                let cc = if *n == 1 { 0 } else { c };
                self.data[rr * n + cc]
            }
            s => panic!("rank {} is not used by the export", s.len()),
        }
    }
}

/// `[rows, cols]` of a broadcast of `a` and `b` (the export's values are at most 2-D).
fn broadcast(a: &Value, b: &Value) -> (usize, usize) {
    let dims = |v: &Value| match v.shape.as_slice() {
        [] => (1, 1),
        [n] => (1, *n),
        [m, n] => (*m, *n),
        s => panic!("rank {}", s.len()),
    };
    let ((ar, ac), (br, bc)) = (dims(a), dims(b));
    (ar.max(br), ac.max(bc))
}

fn binary(a: &Value, b: &Value, f: impl Fn(f64, f64) -> f64) -> Value {
    let (rows, cols) = broadcast(a, b);
    let mut data = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        for c in 0..cols {
            data.push(f(a.at(r, c), b.at(r, c)));
        }
    }
    Value {
        data,
        shape: vec![rows, cols],
        double: a.double,
    }
    .rounded()
}

fn unary(a: &Value, f: impl Fn(f64) -> f64) -> Value {
    Value {
        data: a.data.iter().map(|&v| f(v)).collect(),
        ..a.clone()
    }
    .rounded()
}

/// Run `graph` on `feeds` with the semantics of the ONNX operators it uses.
fn interpret(graph: &GraphProto, feeds: &[(&str, Value)]) -> HashMap<String, Value> {
    let mut env: HashMap<String, Value> = graph
        .initializer
        .iter()
        .map(|t| (t.name.clone(), Value::of(t)))
        .collect();
    env.extend(feeds.iter().map(|(k, v)| (k.to_string(), v.clone())));
    for node in &graph.node {
        let arg = |i: usize| -> &Value {
            env.get(&node.input[i]).unwrap_or_else(|| {
                panic!("{} reads `{}` before it exists", node.name, node.input[i])
            })
        };
        let out = match node.op_type.as_str() {
            "Cast" => {
                let to = node.attribute[0].i.expect("Cast's `to`");
                let double = to == i64::from(DATA_TYPE_DOUBLE);
                Value {
                    double,
                    ..arg(0).clone()
                }
                .rounded()
            }
            "Sub" => binary(arg(0), arg(1), |a, b| a - b),
            "Div" => binary(arg(0), arg(1), |a, b| a / b),
            "Mul" => binary(arg(0), arg(1), |a, b| a * b),
            "Add" => binary(arg(0), arg(1), |a, b| a + b),
            "Max" => binary(arg(0), arg(1), f64::max),
            "Min" => binary(arg(0), arg(1), f64::min),
            "Pow" => binary(arg(0), arg(1), f64::powf),
            "Clip" => {
                let (lo, hi) = (arg(1).data[0], arg(2).data[0]);
                unary(arg(0), |v| v.clamp(lo, hi))
            }
            "Relu" => unary(arg(0), |v| v.max(0.0)),
            "Tanh" => unary(arg(0), f64::tanh),
            "Abs" => unary(arg(0), f64::abs),
            "Sign" => unary(arg(0), |v| if v == 0.0 { 0.0 } else { v.signum() }),
            "Gemm" => {
                assert!(
                    node.attribute.is_empty(),
                    "plain Gemm: alpha = beta = 1, no transpose"
                );
                let (x, w, b) = (arg(0), arg(1), arg(2));
                let (n, k, o) = (x.shape[0], x.shape[1], w.shape[1]);
                assert_eq!(w.shape[0], k, "{}: inner dimensions", node.name);
                let mut data = vec![0.0; n * o];
                for r in 0..n {
                    for c in 0..o {
                        let dot: f64 = (0..k).map(|j| x.data[r * k + j] * w.data[j * o + c]).sum();
                        data[r * o + c] = dot + b.at(r, c);
                    }
                }
                Value {
                    data,
                    shape: vec![n, o],
                    double: false,
                }
                .rounded()
            }
            "Slice" => {
                let (x, start, end) = (arg(0), arg(1).data[0] as usize, arg(2).data[0] as usize);
                assert_eq!(arg(3).data, vec![1.0], "slices along the columns");
                let (n, d) = (x.shape[0], x.shape[1]);
                let data = (0..n)
                    .flat_map(|r| (start..end.min(d)).map(move |c| (r, c)))
                    .map(|(r, c)| x.data[r * d + c])
                    .collect();
                Value {
                    data,
                    shape: vec![n, end.min(d) - start],
                    double: x.double,
                }
            }
            op => panic!("operator {op} is not expected in the export"),
        };
        env.insert(node.output[0].clone(), out);
    }
    env
}

fn shape_of(v: &ValueInfoProto) -> Vec<String> {
    let t = v
        .r#type
        .as_ref()
        .and_then(|t| t.tensor_type.as_ref())
        .expect("tensor type");
    assert_eq!(t.elem_type, DATA_TYPE_FLOAT, "{}", v.name);
    t.shape
        .as_ref()
        .expect("shape")
        .dim
        .iter()
        .map(|d| match &d.value {
            Some(DimensionValue::DimValue(n)) => n.to_string(),
            Some(DimensionValue::DimParam(p)) => p.clone(),
            None => "?".into(),
        })
        .collect()
}

fn observations(values: &[f32], d: usize) -> Value {
    Value {
        data: values.iter().map(|&v| f64::from(v)).collect(),
        shape: vec![values.len() / d, d],
        double: false,
    }
}

#[test]
fn the_exported_graph_parses_back_and_acts_as_the_rust_policy() {
    let tmp = tempfile::tempdir().expect("tmp");
    let run = train_reach(tmp.path());
    let out = tmp.path().join("policy.onnx");
    let o = bin(&[
        "export",
        "--run",
        &run.display().to_string(),
        "--out",
        &out.display().to_string(),
    ]);
    let stdout = common::success_stdout(&o);
    assert!(stdout.contains("opset 17"), "{stdout}");

    let model = ModelProto::decode(std::fs::read(&out).expect("read").as_slice()).expect("decode");
    assert_eq!(model.ir_version, onnx::IR_VERSION);
    assert_eq!(model.opset_import.len(), 1);
    assert_eq!(model.opset_import[0].domain, "");
    assert_eq!(model.opset_import[0].version, onnx::OPSET);
    assert_eq!(model.producer_name, "brickgrasp");
    let task = model
        .metadata_props
        .iter()
        .find(|p| p.key == "brickgrasp.task");
    assert_eq!(task.map(|p| p.value.as_str()), Some("reach"));
    let graph = model.graph.as_ref().expect("graph");
    let (cfg, mut policy) = ActorPolicy::from_run(&run).expect("policy");
    let (d, k) = (policy.obs_dim(), policy.act_dim());
    let names = |v: &[ValueInfoProto]| v.iter().map(|v| v.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&graph.input), vec!["observation"]);
    assert_eq!(names(&graph.output), vec!["action", "joint_target_delta"]);
    assert_eq!(
        shape_of(&graph.input[0]),
        vec!["batch".to_string(), d.to_string()]
    );
    assert_eq!(
        shape_of(&graph.output[0]),
        vec!["batch".to_string(), k.to_string()]
    );
    assert_eq!(
        shape_of(&graph.output[1]),
        vec!["batch".to_string(), "6".to_string()]
    );
    let ops: Vec<&str> = graph.node.iter().map(|n| n.op_type.as_str()).collect();
    assert_eq!(
        ops,
        [
            "Cast", "Sub", "Div", "Clip", "Cast", // the normaliser
            "Gemm", "Relu", "Gemm", "Relu", // the trunk, hidden = [32, 24]
            "Gemm", "Tanh", // the Gaussian's mean, squashed
            "Mul", "Max", "Min", // scale, speed limit
        ]
    );

    let (obs, od) = recorded_observations(&run, 300);
    assert_eq!(od, d);
    let rust = policy.act(&obs, obs.len() / d, true).expect("act");
    let values = interpret(graph, &[("observation", observations(&obs, d))]);
    let action = &values["action"];
    assert_eq!(action.shape, vec![obs.len() / d, k]);
    let worst = action
        .data
        .iter()
        .zip(&rust)
        .map(|(a, b)| (a - f64::from(*b)).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 1e-5,
        "largest difference from the Rust policy: {worst}"
    );
    // Not a constant: the actions vary over the recorded states.
    assert!(rust.iter().any(|a| (a - rust[0]).abs() > 1e-3));

    // The joint-target change is the reach env's: action x 2 deg, within the speed limit.
    let map = ActionMap::of(&cfg).expect("map").expect("an arm");
    let delta = &values["joint_target_delta"];
    for (r, row) in rust.chunks(k).enumerate() {
        for (j, &a) in row.iter().enumerate().take(map.dof) {
            let want = (f64::from(a) * cfg.task.action_scale_deg.to_radians())
                .clamp(-map.max_delta[j], map.max_delta[j]);
            let got = delta.data[r * map.dof + j];
            assert!((got - want).abs() < 1e-6, "joint {j}: {got} vs {want}");
        }
    }
    a_near_scale_an_exponent_and_a_gripper_column_map_as_the_env_maps_them(&run);
}

/// The action map's other branches, on the same actor.
fn a_near_scale_an_exponent_and_a_gripper_column_map_as_the_env_maps_them(run: &Path) {
    let (_, mut policy) = ActorPolicy::from_run(run).expect("policy");
    let k = policy.act_dim();
    let task = TaskConfig {
        action_scale_deg: 2.0,
        action_scale_near_deg: 0.5,
        action_scale_near_mm: 200.0,
        action_exponent: 2.0,
        ..TaskConfig::default()
    };
    // The last action column stands for a gripper: not a joint.
    let dof = k - 1;
    let map = ActionMap {
        dof,
        scale_rad: task.action_scale_deg.to_radians(),
        near: Some((task.action_scale_near_deg.to_radians(), 0.2)),
        exponent: task.action_exponent,
        max_delta: (0..dof).map(|j| 0.01 + 0.004 * j as f64).collect(),
    };
    let model =
        onnx::policy_model(policy.actor(), policy.normalizer(), Some(&map), vec![]).expect("model");
    let bytes = model.encode_to_vec();
    let graph = ModelProto::decode(bytes.as_slice())
        .expect("decode")
        .graph
        .expect("graph");
    assert_eq!(graph.input[1].name, onnx::INPUT_TCP_DISTANCE);
    assert_eq!(
        shape_of(&graph.output[1]),
        vec!["batch".to_string(), dof.to_string()]
    );
    let (obs, d) = recorded_observations(run, 40);
    let n = obs.len() / d;
    let dist: Vec<f32> = (0..n).map(|i| i as f32 * 0.01).collect();
    let values = interpret(
        &graph,
        &[
            ("observation", observations(&obs, d)),
            (
                "tcp_distance_m",
                Value {
                    data: dist.iter().map(|&v| f64::from(v)).collect(),
                    shape: vec![n, 1],
                    double: false,
                },
            ),
        ],
    );
    let rust = policy.act(&obs, n, true).expect("act");
    let delta = &values["joint_target_delta"];
    assert_eq!(delta.shape, vec![n, dof]);
    for (r, row) in rust.chunks(k).enumerate() {
        let scale = brickgrasp::task::action_scale(&task, f64::from(dist[r]));
        for (j, &a) in row.iter().enumerate().take(dof) {
            let want = (brickgrasp::task::shape_action(f64::from(a), task.action_exponent) * scale)
                .clamp(-map.max_delta[j], map.max_delta[j]);
            let got = delta.data[r * dof + j];
            assert!(
                (got - want).abs() < 1e-6,
                "row {r} joint {j}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn a_missing_or_damaged_run_is_refused_in_one_line() {
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("policy.onnx").display().to_string();
    let missing = tmp.path().join("nope").display().to_string();
    let o = bin(&["export", "--run", &missing, "--out", &out]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        e.starts_with("error: run folder") && e.contains("nope"),
        "{e}"
    );
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");

    let damaged = tmp.path().join("damaged");
    std::fs::create_dir_all(damaged.join("checkpoint")).expect("mkdir");
    std::fs::write(damaged.join("config.toml"), "").expect("config");
    std::fs::write(damaged.join("checkpoint/meta.json"), "{ not json").expect("meta");
    std::fs::write(damaged.join("checkpoint/agent.safetensors"), b"garbage").expect("tensors");
    let o = bin(&[
        "export",
        "--run",
        &damaged.display().to_string(),
        "--out",
        &out,
    ]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        e.starts_with("error: export") && e.contains("damaged"),
        "{e}"
    );
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(
        !Path::new(&out).exists(),
        "no file written for a refused run"
    );
}
