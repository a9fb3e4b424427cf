//! The schema registry: every schema a recording embeds, taken byte for byte from
//! `schemas/` at build time, and the topic table of section 2 of the format.

/// The encoded `FileDescriptorSet` of `schemas/stagecal/v1/sample_block.proto`
/// (compiled by protox in `build.rs`).
pub const SAMPLE_BLOCK_FDS: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/stagecal_v1.fds"));

/// `schemas/session.schema.json`.
pub const SESSION_SCHEMA: &str = include_str!("../../schemas/session.schema.json");
/// `schemas/screw_command.schema.json`.
pub const SCREW_COMMAND_SCHEMA: &str = include_str!("../../schemas/screw_command.schema.json");
/// `schemas/preview.schema.json`.
pub const PREVIEW_SCHEMA: &str = include_str!("../../schemas/preview.schema.json");
/// `schemas/point.schema.json`.
pub const POINT_SCHEMA: &str = include_str!("../../schemas/point.schema.json");
/// `schemas/event.schema.json`.
pub const EVENT_SCHEMA: &str = include_str!("../../schemas/event.schema.json");

/// The kind of a topic of format v1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TopicKind {
    /// `/session`.
    Session,
    /// `/daq/aiN`.
    Daq(u32),
    /// `/screw/command`.
    Command,
    /// `/stage/preview`.
    Preview,
    /// `/calibration/point`.
    Point,
    /// `/events`.
    Events,
}

/// How one kind of topic is written: names and encodings of section 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicSpec {
    /// Message encoding (`json` or `protobuf`).
    pub message_encoding: &'static str,
    /// Schema name.
    pub schema_name: &'static str,
    /// Schema encoding (`jsonschema` or `protobuf`).
    pub schema_encoding: &'static str,
    /// Schema bytes.
    pub schema_data: &'static [u8],
    /// Path of the schema file in the repository.
    pub schema_file: &'static str,
}

/// Number of analog inputs of the NI USB-4432 (ai0 … ai4).
pub const DAQ_CHANNELS: u32 = 5;

impl TopicKind {
    /// Parses a topic name of format v1.
    pub fn parse(topic: &str) -> Option<TopicKind> {
        match topic {
            "/session" => Some(TopicKind::Session),
            "/screw/command" => Some(TopicKind::Command),
            "/stage/preview" => Some(TopicKind::Preview),
            "/calibration/point" => Some(TopicKind::Point),
            "/events" => Some(TopicKind::Events),
            t => {
                let n = t.strip_prefix("/daq/ai")?;
                // Reject "+1", "01" and the like: exactly the decimal index.
                if n.is_empty()
                    || !n.bytes().all(|b| b.is_ascii_digit())
                    || (n.len() > 1 && n.starts_with('0'))
                {
                    return None;
                }
                n.parse().ok().map(TopicKind::Daq)
            }
        }
    }

    /// The topic name.
    pub fn topic(self) -> String {
        match self {
            TopicKind::Session => "/session".into(),
            TopicKind::Daq(n) => format!("/daq/ai{n}"),
            TopicKind::Command => "/screw/command".into(),
            TopicKind::Preview => "/stage/preview".into(),
            TopicKind::Point => "/calibration/point".into(),
            TopicKind::Events => "/events".into(),
        }
    }

    /// Encodings and schema of this kind of topic.
    pub fn spec(self) -> TopicSpec {
        let json = |name, data: &'static str, file| TopicSpec {
            message_encoding: "json",
            schema_name: name,
            schema_encoding: "jsonschema",
            schema_data: data.as_bytes(),
            schema_file: file,
        };
        match self {
            TopicKind::Session => json(
                "stagecal.Session",
                SESSION_SCHEMA,
                "schemas/session.schema.json",
            ),
            TopicKind::Daq(_) => TopicSpec {
                message_encoding: "protobuf",
                schema_name: "stagecal.v1.SampleBlock",
                schema_encoding: "protobuf",
                schema_data: SAMPLE_BLOCK_FDS,
                schema_file: "schemas/stagecal/v1/sample_block.proto",
            },
            TopicKind::Command => json(
                "stagecal.ScrewCommand",
                SCREW_COMMAND_SCHEMA,
                "schemas/screw_command.schema.json",
            ),
            TopicKind::Preview => json(
                "stagecal.Preview",
                PREVIEW_SCHEMA,
                "schemas/preview.schema.json",
            ),
            TopicKind::Point => json("stagecal.Point", POINT_SCHEMA, "schemas/point.schema.json"),
            TopicKind::Events => json("stagecal.Event", EVENT_SCHEMA, "schemas/event.schema.json"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn topic_names_round_trip() {
        for k in [
            TopicKind::Session,
            TopicKind::Daq(0),
            TopicKind::Daq(4),
            TopicKind::Command,
            TopicKind::Preview,
            TopicKind::Point,
            TopicKind::Events,
        ] {
            assert_eq!(TopicKind::parse(&k.topic()), Some(k));
        }
        assert_eq!(TopicKind::parse("/daq/ai"), None);
        assert_eq!(TopicKind::parse("/daq/ai01"), None);
        assert_eq!(TopicKind::parse("/daq/ai+1"), None);
        assert_eq!(TopicKind::parse("/other"), None);
    }

    #[test]
    fn descriptor_set_describes_sample_block() {
        let fds = prost_types::FileDescriptorSet::decode(SAMPLE_BLOCK_FDS).unwrap();
        let file = fds
            .file
            .iter()
            .find(|f| f.name() == "stagecal/v1/sample_block.proto")
            .expect("file in set");
        assert_eq!(file.package(), "stagecal.v1");
        let msg = &file.message_type[0];
        assert_eq!(msg.name(), "SampleBlock");
        let names: Vec<_> = msg.field.iter().map(|f| (f.name(), f.number())).collect();
        assert_eq!(
            names,
            [
                ("channel", 1),
                ("first_sample", 2),
                ("sample_rate_hz", 3),
                ("counts", 4)
            ]
        );
    }

    #[test]
    fn json_schemas_are_objects_without_external_refs() {
        for k in [
            TopicKind::Session,
            TopicKind::Command,
            TopicKind::Preview,
            TopicKind::Point,
            TopicKind::Events,
        ] {
            let spec = k.spec();
            let v: serde_json::Value = serde_json::from_slice(spec.schema_data).unwrap();
            assert_eq!(v["type"], "object", "{}", spec.schema_file);
            assert_eq!(v["title"], spec.schema_name, "{}", spec.schema_file);
            assert!(!String::from_utf8_lossy(spec.schema_data).contains("$ref"));
        }
    }
}
