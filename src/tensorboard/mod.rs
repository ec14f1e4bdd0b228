//! TensorBoard event files of a training (`train.tensorboard`, on by default): the rows
//! of `metrics.csv` as scalars, so that `tensorboard --logdir runs` shows the curves
//! while a run trains.
//!
//! * [`proto`]: the `Event` and `Summary` messages (prost derive structs with the field
//!   numbers of TensorBoard's `.proto` files).
//! * [`record`]: the TFRecord framing with its masked CRC-32C.
//! * [`scalars`]: the run's event file, and how a resume rewrites it.
//!
//! Why our own writer: the crates that write TensorBoard files are unmaintained or
//! generate their messages with `protoc` at build time; a scalar log needs three small
//! messages and a framing of twenty lines.

pub mod proto;
pub mod record;
pub mod scalars;

pub use scalars::{event_files, read_events, row_event, ScalarLog, FILE_PREFIX};
