//! The fleet format's schema: the protobuf descriptor of `schemas/fleet.proto` and the JSON
//! Schemas of the `json` encoding. The reader and the writer both use it.

/// The fleet message package (schemas/fleet.proto).
pub const PACKAGE: &str = "cf_scan.fleet";

/// The FileDescriptorSet of `schemas/fleet.proto`, built in code (no protoc at build time); a
/// test checks it against the .proto file.
pub fn file_descriptor_set() -> Vec<u8> {
    use prost::Message as _;
    use prost_types::field_descriptor_proto::{Label, Type};
    use prost_types::{
        DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet,
    };
    let field = |name: &str, number: i32, ty: Type, label: Label, type_name: Option<&str>| {
        FieldDescriptorProto {
            name: Some(name.into()),
            number: Some(number),
            label: Some(label as i32),
            r#type: Some(ty as i32),
            type_name: type_name.map(|s| s.to_string()),
            json_name: Some(name.into()),
            ..Default::default()
        }
    };
    let o = Label::Optional;
    let ego = DescriptorProto {
        name: Some("EgoState".into()),
        field: vec![
            field("stamp_ns", 1, Type::Int64, o, None),
            field("vehicle_id", 2, Type::String, o, None),
            field("speed", 3, Type::Double, o, None),
            field("accel", 4, Type::Double, o, None),
            field("lane_id", 5, Type::Int64, o, None),
            field("length", 6, Type::Double, o, None),
        ],
        ..Default::default()
    };
    let list = DescriptorProto {
        name: Some("ObjectList".into()),
        field: vec![
            field("stamp_ns", 1, Type::Int64, o, None),
            field(
                "objects",
                2,
                Type::Message,
                Label::Repeated,
                Some(".cf_scan.fleet.TrackedObject"),
            ),
        ],
        ..Default::default()
    };
    let obj = DescriptorProto {
        name: Some("TrackedObject".into()),
        field: vec![
            field("track_id", 1, Type::Int64, o, None),
            field("class", 2, Type::String, o, None),
            field("lane_id", 3, Type::Int64, o, None),
            field("in_ego_lane", 4, Type::Bool, o, None),
            field("gap", 5, Type::Double, o, None),
            field("speed", 6, Type::Double, o, None),
            field("accel", 7, Type::Double, o, None),
            field("length", 8, Type::Double, o, None),
        ],
        ..Default::default()
    };
    let file = FileDescriptorProto {
        name: Some("cf_scan/fleet.proto".into()),
        package: Some(PACKAGE.into()),
        message_type: vec![ego, list, obj],
        syntax: Some("proto3".into()),
        ..Default::default()
    };
    FileDescriptorSet { file: vec![file] }.encode_to_vec()
}

/// JSON Schemas of the two messages for the `json` encoding (schemas/fleet-*.schema.json).
pub const EGO_JSON_SCHEMA: &str = include_str!("../../../schemas/fleet-ego-state.schema.json");
pub const OBJECTS_JSON_SCHEMA: &str =
    include_str!("../../../schemas/fleet-object-list.schema.json");
