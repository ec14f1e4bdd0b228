//! The deterministic actor as an ONNX graph (opset [`OPSET`], IR version [`IR_VERSION`]):
//!
//! ```text
//! observation [batch, obs_dim] f32
//!   -> Cast f64 -> Sub mean -> Div sqrt(var + 1e-8) -> Clip +-obs_clip -> Cast f32   (the normaliser)
//!   -> (Gemm -> Relu) per hidden layer -> Gemm (the Gaussian's mean) -> Tanh
//!   -> action [batch, act_dim] f32, in [-1, 1]: what the environment steps with
//!   -> the arm's columns -> sign(a) |a|^p * scale -> Max/Min +-speed limit * period
//!   -> joint_target_delta [batch, dof] f32, rad: the change of each motor target
//! ```
//!
//! The normaliser stays nodes of its own instead of being folded into the first layer's
//! weights: its clip makes it non-affine, and in double precision it gives the network
//! bit for bit the input that `eval` gives it (the Rust normaliser works in f64).
//! With `task.action_scale_near_deg` set the scale depends on the TCP's distance from
//! the target, which the graph then takes as a second input, `tcp_distance_m`.

use super::proto::{
    AttributeProto, Dimension, GraphProto, ModelProto, NodeProto, OperatorSetIdProto,
    StringStringEntryProto, TensorProto, ValueInfoProto, ATTRIBUTE_INT, DATA_TYPE_DOUBLE,
    DATA_TYPE_FLOAT,
};
use crate::agent::nets::{Actor, Linear};
use crate::agent::{ActorPolicy, Normalizer};
use crate::config::{Config, TaskKind};
use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use prost::Message as _;
use std::path::Path;

/// The ONNX operator set the graph's nodes bind to (`ai.onnx`, the default domain).
pub const OPSET: i64 = 17;
/// The ONNX IR version of the file (8: the one that goes with opset 17).
pub const IR_VERSION: i64 = 8;
/// Input: raw observations as the environment returns them, `[batch, obs_dim]` f32.
pub const INPUT_OBSERVATION: &str = "observation";
/// Input, only with a distance-dependent action scale: the TCP's distance from the
/// target, `[batch, 1]` f32, m.
pub const INPUT_TCP_DISTANCE: &str = "tcp_distance_m";
/// Output: the deterministic action `tanh(mean)`, `[batch, act_dim]` f32 in [-1, 1].
pub const OUTPUT_ACTION: &str = "action";
/// Output (arm tasks): the change of each arm joint's motor target for this control
/// step, `[batch, dof]` f32, rad.
pub const OUTPUT_JOINT_DELTA: &str = "joint_target_delta";

/// The batch dimension's name.
const BATCH: &str = "batch";

/// How the task turns an action into joint-target changes (`task::action_scale`,
/// `task::shape_action` and the joints' speed limits, as the reach env applies them).
#[derive(Clone, Debug, PartialEq)]
pub struct ActionMap {
    /// Arm joints: the first `dof` action columns.
    pub dof: usize,
    /// Target change at action 1 away from the target, rad.
    pub scale_rad: f64,
    /// With a finer scale near the target: that scale (rad) and the distance (m) over
    /// which it grows to `scale_rad`.
    pub near: Option<(f64, f64)>,
    /// The action map's exponent `p` of `sign(a) |a|^p`.
    pub exponent: f64,
    /// Per joint, the largest change in one control step (speed limit times period), rad.
    pub max_delta: Vec<f64>,
}

impl ActionMap {
    /// The action map of `cfg`'s task on its robot; `None` for the point task (no arm).
    pub fn of(cfg: &Config) -> Result<Option<Self>> {
        if cfg.task.kind == TaskKind::Point {
            return Ok(None);
        }
        let robot = crate::robot::Robot::from_config(&cfg.robot)?;
        let t = &cfg.task;
        let dof = robot.dof();
        Ok(Some(ActionMap {
            dof,
            scale_rad: t.action_scale_deg.to_radians(),
            near: (t.action_scale_near_deg > 0.0).then(|| {
                (
                    t.action_scale_near_deg.to_radians(),
                    t.action_scale_near_mm / 1000.0,
                )
            }),
            exponent: t.action_exponent,
            max_delta: (0..dof)
                .map(|i| robot.arm_joint(i).max_velocity * t.control_period_s)
                .collect(),
        }))
    }
}

/// What [`export_run`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Exported {
    pub obs_dim: usize,
    pub act_dim: usize,
    /// The graph's inputs and outputs, in order.
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    /// Size of the file, bytes.
    pub bytes: usize,
}

/// Load the policy of `run` as `eval` does (its latest checkpoint; the averaged actor
/// where the run kept one) and write it to `out` as ONNX.
pub fn export_run(run: &Path, out: &Path) -> Result<Exported> {
    let (cfg, policy) = ActorPolicy::from_run(run)?;
    let map = ActionMap::of(&cfg)?;
    let meta = vec![
        ("brickgrasp.run".to_string(), run.display().to_string()),
        (
            "brickgrasp.task".to_string(),
            cfg.task.kind.name().to_string(),
        ),
        (
            "brickgrasp.algo".to_string(),
            cfg.agent.algo.name().to_string(),
        ),
        (
            "brickgrasp.control_period_s".to_string(),
            cfg.task.control_period_s.to_string(),
        ),
    ];
    let model = policy_model(policy.actor(), policy.normalizer(), map.as_ref(), meta)?;
    let bytes = model.encode_to_vec();
    write_atomic(out, &bytes)?;
    let graph = model.graph.unwrap_or_default();
    Ok(Exported {
        obs_dim: policy.obs_dim(),
        act_dim: policy.act_dim(),
        inputs: graph.input.into_iter().map(|v| v.name).collect(),
        outputs: graph.output.into_iter().map(|v| v.name).collect(),
        bytes: bytes.len(),
    })
}

/// The model of `actor` behind the frozen `norm`, with `map`'s joint-target output where
/// the task has an arm; `meta` goes into the model's metadata.
pub fn policy_model(
    actor: &Actor,
    norm: &Normalizer,
    map: Option<&ActionMap>,
    meta: Vec<(String, String)>,
) -> Result<ModelProto> {
    let (obs_dim, act_dim) = (actor.obs_dim(), actor.act_dim());
    if norm.dim() != obs_dim {
        return Err(Error::Shape {
            context: "export: normaliser and actor input",
            expected: obs_dim,
            got: norm.dim(),
        });
    }
    if actor.trunk.layer_norm() {
        return Err(Error::InvalidArgument {
            name: "export",
            reason: "an actor with layer normalisation has no ONNX export yet".into(),
        });
    }
    let mut g = Builder::default();
    let mut inputs = vec![ValueInfoProto::tensor(
        INPUT_OBSERVATION,
        DATA_TYPE_FLOAT,
        vec![Dimension::named(BATCH), Dimension::fixed(obs_dim)],
        "raw observations, as the environment returns them (the task's layout, docs/task.md)",
    )];
    let mut h = match norm.clip {
        Some(clip) => normaliser(&mut g, norm, clip),
        None => INPUT_OBSERVATION.to_string(),
    };
    for (i, layer) in actor.trunk.layers.iter().enumerate() {
        let z = dense(&mut g, &format!("trunk.l{i}"), &h, layer)?;
        h = g.node("Relu", &[&z], &format!("trunk.l{i}.relu"), vec![]);
    }
    let mean = dense(&mut g, "mean", &h, &actor.head.mean)?;
    g.node_to("Tanh", &[&mean], OUTPUT_ACTION, vec![]);
    let mut outputs = vec![ValueInfoProto::tensor(
        OUTPUT_ACTION,
        DATA_TYPE_FLOAT,
        vec![Dimension::named(BATCH), Dimension::fixed(act_dim)],
        "the deterministic action tanh(mean) in [-1, 1], what the environment steps with",
    )];
    if let Some(map) = map {
        if map.dof > act_dim || map.max_delta.len() != map.dof {
            return Err(Error::Shape {
                context: "export: arm joints within the actions",
                expected: act_dim,
                got: map.dof,
            });
        }
        if map.near.is_some() {
            inputs.push(ValueInfoProto::tensor(
                INPUT_TCP_DISTANCE,
                DATA_TYPE_FLOAT,
                vec![Dimension::named(BATCH), Dimension::fixed(1)],
                "the TCP's distance from the target, m (the action scale shrinks near it)",
            ));
        }
        joint_deltas(&mut g, map, act_dim);
        outputs.push(ValueInfoProto::tensor(
            OUTPUT_JOINT_DELTA,
            DATA_TYPE_FLOAT,
            vec![Dimension::named(BATCH), Dimension::fixed(map.dof)],
            "change of each arm joint's motor target for this control step, rad (add to the targets, clamp to the joint ranges)",
        ));
    }
    let graph = GraphProto {
        node: g.nodes,
        name: "brickgrasp_actor".into(),
        initializer: g.constants,
        doc_string: "brickgrasp's deterministic SAC actor, observation normaliser included".into(),
        input: inputs,
        output: outputs,
    };
    Ok(ModelProto {
        ir_version: IR_VERSION,
        producer_name: "brickgrasp".into(),
        producer_version: crate::version::code_version(),
        domain: "brickgrasp".into(),
        model_version: 1,
        doc_string: "brickgrasp export: docs/export.md".into(),
        graph: Some(graph),
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: OPSET,
        }],
        metadata_props: meta
            .into_iter()
            .map(|(key, value)| StringStringEntryProto { key, value })
            .collect(),
    })
}

/// `clip((f64(x) - mean) / sqrt(var + eps), -clip, clip)` as f32: the Rust normaliser's
/// arithmetic, operation for operation.
fn normaliser(g: &mut Builder, norm: &Normalizer, clip: f64) -> String {
    let d = norm.dim();
    let std: Vec<f64> = norm
        .var
        .iter()
        .map(|v| (v + Normalizer::EPS).sqrt())
        .collect();
    g.constants
        .push(TensorProto::f64("obs.mean", &[d], &norm.mean));
    g.constants.push(TensorProto::f64("obs.std", &[d], &std));
    g.constants
        .push(TensorProto::f64("obs.clip_min", &[], &[-clip]));
    g.constants
        .push(TensorProto::f64("obs.clip_max", &[], &[clip]));
    let x = g.node(
        "Cast",
        &[INPUT_OBSERVATION],
        "obs.f64",
        vec![int_attr("to", i64::from(DATA_TYPE_DOUBLE))],
    );
    let centred = g.node("Sub", &[&x, "obs.mean"], "obs.centred", vec![]);
    let scaled = g.node("Div", &[&centred, "obs.std"], "obs.scaled", vec![]);
    let clipped = g.node(
        "Clip",
        &[&scaled, "obs.clip_min", "obs.clip_max"],
        "obs.clipped",
        vec![],
    );
    g.node(
        "Cast",
        &[&clipped],
        "obs.normalized",
        vec![int_attr("to", i64::from(DATA_TYPE_FLOAT))],
    )
}

/// `x W + b` (`Gemm`; W `[in, out]` as the actor stores it).
fn dense(g: &mut Builder, name: &str, x: &str, layer: &Linear) -> Result<String> {
    let (i, o) = (layer.in_dim(), layer.out_dim());
    let w: Vec<f32> = layer.weight.as_tensor().flatten_all()?.to_vec1()?;
    let b: Vec<f32> = layer.bias.as_tensor().flatten_all()?.to_vec1()?;
    let (wn, bn) = (format!("{name}.weight"), format!("{name}.bias"));
    g.constants.push(TensorProto::f32(&wn, &[i, o], &w));
    g.constants.push(TensorProto::f32(&bn, &[o], &b));
    Ok(g.node("Gemm", &[x, &wn, &bn], name, vec![]))
}

/// The reach env's action map on the first `map.dof` columns of `action`.
fn joint_deltas(g: &mut Builder, map: &ActionMap, act_dim: usize) {
    let mut a = OUTPUT_ACTION.to_string();
    if map.dof < act_dim {
        // The columns after the arm's (the gripper's) are not joint targets.
        g.constants.push(TensorProto::i64("arm.starts", &[1], &[0]));
        g.constants
            .push(TensorProto::i64("arm.ends", &[1], &[map.dof as i64]));
        g.constants.push(TensorProto::i64("arm.axes", &[1], &[1]));
        a = g.node(
            "Slice",
            &[&a, "arm.starts", "arm.ends", "arm.axes"],
            "arm.action",
            vec![],
        );
    }
    if map.exponent != 1.0 {
        g.constants.push(TensorProto::f32(
            "arm.exponent",
            &[],
            &[map.exponent as f32],
        ));
        let sign = g.node("Sign", &[&a], "arm.sign", vec![]);
        let abs = g.node("Abs", &[&a], "arm.abs", vec![]);
        let pow = g.node("Pow", &[&abs, "arm.exponent"], "arm.pow", vec![]);
        a = g.node("Mul", &[&sign, &pow], "arm.shaped", vec![]);
    }
    let scale = match map.near {
        None => {
            g.constants
                .push(TensorProto::f32("arm.scale", &[], &[map.scale_rad as f32]));
            "arm.scale".to_string()
        }
        Some((near_rad, near_m)) => {
            // near + (far - near) * clamp(d / near_m, 0, 1), per row.
            g.constants.push(TensorProto::f32(
                "arm.inv_near_m",
                &[],
                &[(1.0 / near_m) as f32],
            ));
            g.constants.push(TensorProto::f32("arm.zero", &[], &[0.0]));
            g.constants.push(TensorProto::f32("arm.one", &[], &[1.0]));
            g.constants.push(TensorProto::f32(
                "arm.scale_span",
                &[],
                &[(map.scale_rad - near_rad) as f32],
            ));
            g.constants
                .push(TensorProto::f32("arm.scale_near", &[], &[near_rad as f32]));
            let f = g.node(
                "Mul",
                &[INPUT_TCP_DISTANCE, "arm.inv_near_m"],
                "arm.near_fraction",
                vec![],
            );
            let f = g.node(
                "Clip",
                &[&f, "arm.zero", "arm.one"],
                "arm.near_fraction.clipped",
                vec![],
            );
            let span = g.node("Mul", &[&f, "arm.scale_span"], "arm.scale_part", vec![]);
            g.node("Add", &[&span, "arm.scale_near"], "arm.scale", vec![])
        }
    };
    let delta = g.node("Mul", &[&a, &scale], "arm.delta", vec![]);
    let hi: Vec<f32> = map.max_delta.iter().map(|&m| m as f32).collect();
    let lo: Vec<f32> = hi.iter().map(|m| -m).collect();
    g.constants
        .push(TensorProto::f32("arm.max_delta", &[map.dof], &hi));
    g.constants
        .push(TensorProto::f32("arm.min_delta", &[map.dof], &lo));
    let low = g.node("Max", &[&delta, "arm.min_delta"], "arm.delta.low", vec![]);
    g.node_to("Min", &[&low, "arm.max_delta"], OUTPUT_JOINT_DELTA, vec![]);
}

fn int_attr(name: &str, i: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        f: None,
        i: Some(i),
        r#type: ATTRIBUTE_INT,
    }
}

/// Nodes and constants as they are added, in topological order.
#[derive(Default)]
struct Builder {
    nodes: Vec<NodeProto>,
    constants: Vec<TensorProto>,
}

impl Builder {
    /// Add `op(inputs)` producing the value `out` (also the node's name); returns `out`.
    fn node(
        &mut self,
        op: &str,
        inputs: &[&str],
        out: &str,
        attribute: Vec<AttributeProto>,
    ) -> String {
        self.node_to(op, inputs, out, attribute);
        out.to_string()
    }

    fn node_to(&mut self, op: &str, inputs: &[&str], out: &str, attribute: Vec<AttributeProto>) {
        self.nodes.push(NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![out.to_string()],
            name: out.to_string(),
            op_type: op.to_string(),
            attribute,
            doc_string: String::new(),
            domain: String::new(),
        });
    }
}
