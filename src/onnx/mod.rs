//! A trained run's deterministic actor as an ONNX model, for a robot controller
//! (`brickgrasp export --run R --out policy.onnx`; docs/export.md).
//!
//! * [`proto`]: the ONNX messages (prost derive structs with the field numbers of
//!   ONNX's `onnx.proto`).
//! * [`graph`]: the actor and its frozen observation normaliser as one graph, with the
//!   task's action map after it; [`export_run`] loads a run the way `eval` does and
//!   writes the file.

pub mod graph;
pub mod proto;

pub use graph::{
    export_run, policy_model, ActionMap, Exported, INPUT_OBSERVATION, INPUT_TCP_DISTANCE,
    IR_VERSION, OPSET, OUTPUT_ACTION, OUTPUT_JOINT_DELTA,
};
