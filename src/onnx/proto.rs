//! The ONNX messages the export writes, as prost derive structs. Each field carries the
//! number it has in ONNX's published `onnx/onnx.proto` (proto2, package `onnx`), so
//! these structs read and write the same bytes as the generated code of any other
//! protobuf library; fields the export never sets are left out (a decoder skips
//! unknown fields, so a full model still decodes into these structs).
//!
//! Why derive structs and not code generated from the `.proto` at build time: the
//! subset is a dozen small messages, and generating them would need `protoc` (or a
//! Rust protobuf compiler and its dependencies) in every build for no gain;
//! onnxruntime loading the file (tests/python/test_onnx_export.py) checks the field
//! numbers against the real schema.

/// `TensorProto.DataType.FLOAT`.
pub const DATA_TYPE_FLOAT: i32 = 1;
/// `TensorProto.DataType.INT64`.
pub const DATA_TYPE_INT64: i32 = 7;
/// `TensorProto.DataType.DOUBLE`.
pub const DATA_TYPE_DOUBLE: i32 = 11;

/// `AttributeProto.AttributeType.FLOAT`.
pub const ATTRIBUTE_FLOAT: i32 = 1;
/// `AttributeProto.AttributeType.INT`.
pub const ATTRIBUTE_INT: i32 = 2;

/// `ModelProto`: the file.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ModelProto {
    #[prost(int64, tag = "1")]
    pub ir_version: i64,
    #[prost(string, tag = "2")]
    pub producer_name: String,
    #[prost(string, tag = "3")]
    pub producer_version: String,
    #[prost(string, tag = "4")]
    pub domain: String,
    #[prost(int64, tag = "5")]
    pub model_version: i64,
    #[prost(string, tag = "6")]
    pub doc_string: String,
    #[prost(message, optional, tag = "7")]
    pub graph: Option<GraphProto>,
    #[prost(message, repeated, tag = "8")]
    pub opset_import: Vec<OperatorSetIdProto>,
    #[prost(message, repeated, tag = "14")]
    pub metadata_props: Vec<StringStringEntryProto>,
}

/// `OperatorSetIdProto`: which operator set (and version) the nodes bind to.
#[derive(Clone, PartialEq, prost::Message)]
pub struct OperatorSetIdProto {
    /// Empty: the default `ai.onnx` domain.
    #[prost(string, tag = "1")]
    pub domain: String,
    #[prost(int64, tag = "2")]
    pub version: i64,
}

/// `StringStringEntryProto`: one metadata pair.
#[derive(Clone, PartialEq, prost::Message)]
pub struct StringStringEntryProto {
    #[prost(string, tag = "1")]
    pub key: String,
    #[prost(string, tag = "2")]
    pub value: String,
}

/// `GraphProto`: nodes in topological order, constants, inputs and outputs.
#[derive(Clone, PartialEq, prost::Message)]
pub struct GraphProto {
    #[prost(message, repeated, tag = "1")]
    pub node: Vec<NodeProto>,
    #[prost(string, tag = "2")]
    pub name: String,
    #[prost(message, repeated, tag = "5")]
    pub initializer: Vec<TensorProto>,
    #[prost(string, tag = "10")]
    pub doc_string: String,
    #[prost(message, repeated, tag = "11")]
    pub input: Vec<ValueInfoProto>,
    #[prost(message, repeated, tag = "12")]
    pub output: Vec<ValueInfoProto>,
}

/// `NodeProto`: one operator application.
#[derive(Clone, PartialEq, prost::Message)]
pub struct NodeProto {
    #[prost(string, repeated, tag = "1")]
    pub input: Vec<String>,
    #[prost(string, repeated, tag = "2")]
    pub output: Vec<String>,
    #[prost(string, tag = "3")]
    pub name: String,
    #[prost(string, tag = "4")]
    pub op_type: String,
    #[prost(message, repeated, tag = "5")]
    pub attribute: Vec<AttributeProto>,
    #[prost(string, tag = "6")]
    pub doc_string: String,
    #[prost(string, tag = "7")]
    pub domain: String,
}

/// `AttributeProto`, for the scalar attributes the export uses (`type` says which of
/// `f` and `i` holds the value; both are optional so that a zero is still written).
#[derive(Clone, PartialEq, prost::Message)]
pub struct AttributeProto {
    #[prost(string, tag = "1")]
    pub name: String,
    #[prost(float, optional, tag = "2")]
    pub f: Option<f32>,
    #[prost(int64, optional, tag = "3")]
    pub i: Option<i64>,
    #[prost(int32, tag = "20")]
    pub r#type: i32,
}

/// `TensorProto`: a constant (initializer), little-endian in `raw_data`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct TensorProto {
    #[prost(int64, repeated, tag = "1")]
    pub dims: Vec<i64>,
    #[prost(int32, tag = "2")]
    pub data_type: i32,
    #[prost(string, tag = "8")]
    pub name: String,
    #[prost(bytes = "vec", tag = "9")]
    pub raw_data: Vec<u8>,
    #[prost(string, tag = "12")]
    pub doc_string: String,
}

/// `ValueInfoProto`: a graph input's or output's name, type and shape.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ValueInfoProto {
    #[prost(string, tag = "1")]
    pub name: String,
    #[prost(message, optional, tag = "2")]
    pub r#type: Option<TypeProto>,
    #[prost(string, tag = "3")]
    pub doc_string: String,
}

/// `TypeProto`, tensors only (its `oneof value` has the tensor type at field 1).
#[derive(Clone, PartialEq, prost::Message)]
pub struct TypeProto {
    #[prost(message, optional, tag = "1")]
    pub tensor_type: Option<TypeProtoTensor>,
}

/// `TypeProto.Tensor`: element type and shape.
#[derive(Clone, PartialEq, prost::Message)]
pub struct TypeProtoTensor {
    #[prost(int32, tag = "1")]
    pub elem_type: i32,
    #[prost(message, optional, tag = "2")]
    pub shape: Option<TensorShapeProto>,
}

/// `TensorShapeProto`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct TensorShapeProto {
    #[prost(message, repeated, tag = "1")]
    pub dim: Vec<Dimension>,
}

/// `TensorShapeProto.Dimension`: a fixed size or a symbolic name.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Dimension {
    #[prost(oneof = "DimensionValue", tags = "1, 2")]
    pub value: Option<DimensionValue>,
}

/// `TensorShapeProto.Dimension.value`.
#[derive(Clone, PartialEq, prost::Oneof)]
pub enum DimensionValue {
    #[prost(int64, tag = "1")]
    DimValue(i64),
    #[prost(string, tag = "2")]
    DimParam(String),
}

impl Dimension {
    /// A fixed size.
    pub fn fixed(n: usize) -> Self {
        Dimension {
            value: Some(DimensionValue::DimValue(n as i64)),
        }
    }

    /// A size named at run time (the batch).
    pub fn named(name: &str) -> Self {
        Dimension {
            value: Some(DimensionValue::DimParam(name.to_string())),
        }
    }
}

impl ValueInfoProto {
    /// A tensor of `elem_type` and `shape`, documented by `doc`.
    pub fn tensor(name: &str, elem_type: i32, shape: Vec<Dimension>, doc: &str) -> Self {
        ValueInfoProto {
            name: name.to_string(),
            r#type: Some(TypeProto {
                tensor_type: Some(TypeProtoTensor {
                    elem_type,
                    shape: Some(TensorShapeProto { dim: shape }),
                }),
            }),
            doc_string: doc.to_string(),
        }
    }
}

impl TensorProto {
    /// A float tensor of `dims` (row-major `values`).
    pub fn f32(name: &str, dims: &[usize], values: &[f32]) -> Self {
        Self::raw(
            name,
            dims,
            DATA_TYPE_FLOAT,
            values.iter().flat_map(|v| v.to_le_bytes()),
        )
    }

    /// A double tensor of `dims`.
    pub fn f64(name: &str, dims: &[usize], values: &[f64]) -> Self {
        Self::raw(
            name,
            dims,
            DATA_TYPE_DOUBLE,
            values.iter().flat_map(|v| v.to_le_bytes()),
        )
    }

    /// An int64 tensor of `dims`.
    pub fn i64(name: &str, dims: &[usize], values: &[i64]) -> Self {
        Self::raw(
            name,
            dims,
            DATA_TYPE_INT64,
            values.iter().flat_map(|v| v.to_le_bytes()),
        )
    }

    fn raw(name: &str, dims: &[usize], data_type: i32, bytes: impl Iterator<Item = u8>) -> Self {
        TensorProto {
            dims: dims.iter().map(|&d| d as i64).collect(),
            data_type,
            name: name.to_string(),
            raw_data: bytes.collect(),
            doc_string: String::new(),
        }
    }

    /// The values of a float tensor; `None` for another type or a ragged buffer.
    pub fn f32_values(&self) -> Option<Vec<f32>> {
        (self.data_type == DATA_TYPE_FLOAT && self.raw_data.len().is_multiple_of(4)).then(|| {
            self.raw_data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        })
    }

    /// The values of a double tensor; `None` for another type or a ragged buffer.
    pub fn f64_values(&self) -> Option<Vec<f64>> {
        (self.data_type == DATA_TYPE_DOUBLE && self.raw_data.len().is_multiple_of(8)).then(|| {
            self.raw_data
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
                .collect()
        })
    }

    /// The values of an int64 tensor; `None` for another type or a ragged buffer.
    pub fn i64_values(&self) -> Option<Vec<i64>> {
        (self.data_type == DATA_TYPE_INT64 && self.raw_data.len().is_multiple_of(8)).then(|| {
            self.raw_data
                .chunks_exact(8)
                .map(|c| i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
                .collect()
        })
    }
}
