//! The DDS participant: writers for PX4's `/fmu/in` topics, readers for its `/fmu/out`
//! topics, with the QoS that matches PX4's uxrce_dds_client.
//!
//! PX4 (through the agent) creates its readers BEST_EFFORT, VOLATILE, KEEP_LAST and its
//! writers BEST_EFFORT, TRANSIENT_LOCAL, KEEP_LAST. A RELIABLE reader here would never
//! match PX4's best-effort writers, so every endpoint here is BEST_EFFORT, VOLATILE,
//! KEEP_LAST (a volatile reader matches a transient-local writer; a volatile writer
//! matches a volatile reader).
//!
//! The API is synchronous and never blocks: [`Px4Dds::publish`] hands a sample to
//! rustdds (its own threads send it), [`Px4Dds::poll`] drains what has arrived. The
//! daemon calls both from its control loop. Samples are raw CDR (see [`crate::wire`]);
//! the rustdds adapters below only strip and add the encapsulation header.
//! [`check_formats`], the start-up format check, waits between its rounds on the
//! caller's sleep (async, so a shared participant stays free meanwhile).

use std::collections::HashMap;
use std::future::Future;
use std::net::IpAddr;
use std::ops::DerefMut;
use std::time::{Duration, Instant};

use rustdds::bytes::Bytes;
use rustdds::no_key::{
    DataReader, DataWriter, Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter,
};
use rustdds::policy::{Durability, History, Reliability};
use rustdds::{
    DataWriterStatus, DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder,
    RepresentationIdentifier, StatusEvented, TopicKind,
};

use crate::Release;
use crate::format_check::{self, FormatError};
use crate::offboard::Input;
use crate::topics::{Direction, Px4Topic};
use crate::wire::{self, CDR_LE_HEADER, WireError};

/// One CDR payload, without the encapsulation header (rustdds adds and strips it).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Payload(pub Vec<u8>);

/// Passes CDR_LE payloads through unchanged.
pub struct RawCdr;

#[derive(Debug, Clone, Copy)]
pub struct RawDecoder;

impl SerializerAdapter<Payload> for RawCdr {
    type Error = std::convert::Infallible;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &Payload) -> Result<Bytes, Self::Error> {
        Ok(Bytes::copy_from_slice(&value.0))
    }
}

impl DeserializerAdapter<Payload> for RawCdr {
    type Error = std::convert::Infallible;
    type Decoded = Payload;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[RepresentationIdentifier::CDR_LE]
    }
    fn transform_decoded(decoded: Payload) -> Payload {
        decoded
    }
}

impl DefaultDecoder<Payload> for RawCdr {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

impl<'de> Decode<'de, Payload> for RawDecoder {
    type Error = std::convert::Infallible;
    fn decode_bytes(
        self,
        input: &'de [u8],
        _: RepresentationIdentifier,
    ) -> Result<Payload, Self::Error> {
        Ok(Payload(input.to_vec()))
    }
}

/// Which side of PX4's topics a participant is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The companion computer (the daemon): writes `/fmu/in`, reads `/fmu/out`.
    Companion,
    /// A stand-in for PX4 and its agent (the SITL shim): writes `/fmu/out` with PX4's
    /// writer QoS (BEST_EFFORT, TRANSIENT_LOCAL), reads `/fmu/in`.
    Px4,
}

/// Where and how to join the DDS domain.
#[derive(Debug, Clone, PartialEq)]
pub struct DdsConfig {
    pub role: Role,
    /// DDS domain id (ROS_DOMAIN_ID; the agent's default is 0).
    pub domain: u16,
    /// PX4's UXRCE_DDS_NS namespace, if any.
    pub namespace: Option<String>,
    pub release: Release,
    /// Interfaces to use for discovery and multicast (e.g. 127.0.0.1 only); all when empty.
    pub only_networks: Vec<IpAddr>,
    /// Topics to read (`/fmu/out` for the companion, `/fmu/in` for PX4's side).
    pub read: Vec<Px4Topic>,
}

impl DdsConfig {
    /// The topics the offboard gate needs: it writes the four `/fmu/in` topics and reads
    /// vehicle_status, vehicle_control_mode, vehicle_command_ack and
    /// message_format_response.
    pub fn gate(domain: u16, namespace: Option<String>, release: Release) -> Self {
        Self {
            role: Role::Companion,
            domain,
            namespace,
            release,
            only_networks: Vec::new(),
            read: vec![
                Px4Topic::VehicleStatus,
                Px4Topic::VehicleControlMode,
                Px4Topic::VehicleCommandAck,
                Px4Topic::MessageFormatResponse,
            ],
        }
    }

    /// PX4's side of the gate: it writes the `/fmu/out` topics (vehicle_status,
    /// vehicle_control_mode, vehicle_command_ack, message_format_response) and reads the
    /// daemon's four `/fmu/in` topics.
    pub fn px4_side(domain: u16, namespace: Option<String>, release: Release) -> Self {
        Self {
            role: Role::Px4,
            domain,
            namespace,
            release,
            only_networks: Vec::new(),
            read: vec![
                Px4Topic::ActuatorMotors,
                Px4Topic::OffboardControlMode,
                Px4Topic::VehicleCommand,
                Px4Topic::MessageFormatRequest,
            ],
        }
    }
}

/// What the participant could not do. The messages carry no "DDS" prefix: each caller
/// says which side it is ("DDS: ...", "DDS face: ...").
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("cannot create {what}: {detail}")]
    Create { what: String, detail: String },
    #[error("writing {topic}: {detail}")]
    Write { topic: String, detail: String },
    #[error("reading {topic}: {detail}")]
    Read { topic: String, detail: String },
    #[error("{0} is not written by this participant (the other side writes it)")]
    NotWritable(Px4Topic),
    #[error("{0} is not read by this participant (add it to DdsConfig::read)")]
    NotRead(Px4Topic),
    #[error(transparent)]
    Wire(#[from] WireError),
}

/// Samples a reader keeps between two polls: enough that an ack is not pushed out by
/// others within one tick.
pub const READER_DEPTH: i32 = 16;

/// PX4's reader QoS (BEST_EFFORT, VOLATILE, KEEP_LAST `depth`), which every endpoint
/// of the companion uses (see the module doc).
pub fn px4_qos(depth: i32) -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
        .build()
}

/// PX4's writer QoS (BEST_EFFORT, TRANSIENT_LOCAL, KEEP_LAST 1), for [`Role::Px4`].
pub fn px4_writer_qos() -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(Reliability::BestEffort)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
        .build()
}

/// The daemon's participant on PX4's DDS domain.
pub struct Px4Dds {
    release: Release,
    namespace: Option<String>,
    writers: HashMap<Px4Topic, DataWriter<Payload, RawCdr>>,
    readers: Vec<(Px4Topic, DataReader<Payload, RawCdr>)>,
    /// Matched readers of the heartbeat writer, as last reported by rustdds.
    heartbeat_readers: i32,
    // Dropped last: the endpoints above belong to it.
    _participant: DomainParticipant,
}

impl Px4Dds {
    pub fn new(config: &DdsConfig) -> Result<Self, TransportError> {
        let create = |what: &str| {
            let what = what.to_string();
            move |e: rustdds::dds::CreateError| TransportError::Create {
                what,
                detail: e.to_string(),
            }
        };
        let mut builder = DomainParticipantBuilder::new(config.domain);
        if !config.only_networks.is_empty() {
            builder = builder.with_only_networks(config.only_networks.iter().copied());
        }
        let participant = builder.build().map_err(create("participant"))?;
        let qos = px4_qos(1);
        let reader_qos = px4_qos(READER_DEPTH);
        let (writes, writer_qos) = match config.role {
            Role::Companion => (Direction::In, None),
            Role::Px4 => (Direction::Out, Some(px4_writer_qos())),
        };
        let publisher = participant
            .create_publisher(&qos)
            .map_err(create("publisher"))?;
        let subscriber = participant
            .create_subscriber(&qos)
            .map_err(create("subscriber"))?;
        let ns = config.namespace.as_deref();
        let topic = |t: Px4Topic| {
            let name = t.topic_name(config.release, ns);
            participant
                .create_topic(name.clone(), t.type_name(), &qos, TopicKind::NoKey)
                .map_err(create(&name))
        };

        let mut writers = HashMap::new();
        for t in Px4Topic::ALL
            .into_iter()
            .filter(|t| t.direction() == writes)
        {
            let w = publisher
                .create_datawriter_no_key::<Payload, RawCdr>(&topic(t)?, writer_qos.clone())
                .map_err(create(&format!("writer {t}")))?;
            writers.insert(t, w);
        }
        let mut readers = Vec::new();
        for &t in &config.read {
            if t.direction() == writes {
                return Err(TransportError::Create {
                    what: format!("reader {t}"),
                    detail: "a topic this side writes".into(),
                });
            }
            let r = subscriber
                .create_datareader_no_key::<Payload, RawCdr>(&topic(t)?, Some(reader_qos.clone()))
                .map_err(create(&format!("reader {t}")))?;
            readers.push((t, r));
        }
        Ok(Self {
            release: config.release,
            namespace: config.namespace.clone(),
            writers,
            readers,
            heartbeat_readers: 0,
            _participant: participant,
        })
    }

    pub fn release(&self) -> Release {
        self.release
    }

    /// The DDS topic name of `topic` as this participant uses it.
    pub fn topic_name(&self, topic: Px4Topic) -> String {
        topic.topic_name(self.release, self.namespace.as_deref())
    }

    /// Publishes one sample (header + CDR, as [`crate::wire`] makes them) on a topic
    /// this side writes.
    pub fn publish(&self, topic: Px4Topic, sample: &[u8]) -> Result<(), TransportError> {
        let writer = self
            .writers
            .get(&topic)
            .ok_or(TransportError::NotWritable(topic))?;
        let payload = sample.strip_prefix(&CDR_LE_HEADER[..]).unwrap_or(sample);
        writer
            .write(Payload(payload.to_vec()), None)
            .map_err(|e| TransportError::Write {
                topic: self.topic_name(topic),
                detail: e.to_string(),
            })
    }

    /// Publishes what the offboard gate asked for; the events (`Engaged`, `Stopped`)
    /// are the caller's to report.
    pub fn publish_outputs(
        &self,
        outputs: &[crate::offboard::Output],
    ) -> Result<(), TransportError> {
        use crate::offboard::Output;
        for o in outputs {
            match o {
                Output::Heartbeat => self.publish(
                    Px4Topic::OffboardControlMode,
                    &wire::offboard_direct_actuator(self.release),
                )?,
                Output::Command(c) => self.publish(
                    Px4Topic::VehicleCommand,
                    &wire::vehicle_command(self.release, c),
                )?,
                Output::Motors(m) => self.publish(
                    Px4Topic::ActuatorMotors,
                    &wire::actuator_motors(self.release, m),
                )?,
                Output::Engaged | Output::Stopped(_) => {}
            }
        }
        Ok(())
    }

    /// Asks PX4 for the format hash of `topic`'s message (message_format_request).
    /// Returns the topic name sent, which PX4 echoes in its response; check the response
    /// with [`crate::format_check::check_response`].
    pub fn request_format(&self, topic: Px4Topic) -> Result<String, TransportError> {
        let name = crate::format_check::request_topic_name(topic.uorb_name(), topic.direction());
        let sample = wire::message_format_request(self.release, &name)?;
        self.publish(Px4Topic::MessageFormatRequest, &sample)?;
        Ok(name)
    }

    /// The message_format_response samples that have arrived, decoded.
    pub fn format_responses(&mut self) -> Result<Vec<wire::FormatResponse>, TransportError> {
        let release = self.release;
        let samples = self.take(Px4Topic::MessageFormatResponse)?;
        Ok(samples
            .iter()
            .map(|s| wire::decode_message_format_response(release, s))
            .collect::<Result<_, _>>()?)
    }

    /// Every sample that has arrived on `topic` since the last call, header included.
    pub fn take(&mut self, topic: Px4Topic) -> Result<Vec<Vec<u8>>, TransportError> {
        let name = self.topic_name(topic);
        let reader = self
            .readers
            .iter_mut()
            .find(|(t, _)| *t == topic)
            .map(|(_, r)| r)
            .ok_or(TransportError::NotRead(topic))?;
        let mut out = Vec::new();
        loop {
            match reader.take_next_sample() {
                Ok(Some(s)) => {
                    let mut sample = CDR_LE_HEADER.to_vec();
                    sample.extend_from_slice(&s.into_value().0);
                    out.push(sample);
                }
                Ok(None) => return Ok(out),
                Err(e) => {
                    return Err(TransportError::Read {
                        topic: name,
                        detail: e.to_string(),
                    });
                }
            }
        }
    }

    /// The gate's inputs that have arrived: a change in whether PX4's reader of the
    /// heartbeat is matched, then vehicle_status, vehicle_control_mode and
    /// vehicle_command_ack samples, decoded, in topic order. A sample that does not
    /// decode is an error naming the message: a layout mismatch must not pass silently.
    pub fn poll(&mut self) -> Result<Vec<Input<'static>>, TransportError> {
        let mut inputs = Vec::new();
        let heartbeat = self.writers.get(&Px4Topic::OffboardControlMode);
        while let Some(status) = heartbeat.and_then(|h| h.try_recv_status()) {
            if let DataWriterStatus::PublicationMatched { current, .. } = status {
                let was = self.heartbeat_readers > 0;
                self.heartbeat_readers = current.count();
                if was != (self.heartbeat_readers > 0) {
                    inputs.push(Input::HeartbeatMatched(self.heartbeat_readers > 0));
                }
            }
        }
        for topic in [
            Px4Topic::VehicleStatus,
            Px4Topic::VehicleControlMode,
            Px4Topic::VehicleCommandAck,
        ] {
            if !self.readers.iter().any(|(t, _)| *t == topic) {
                continue;
            }
            for s in self.take(topic)? {
                inputs.push(match topic {
                    Px4Topic::VehicleStatus => {
                        Input::Status(wire::decode_vehicle_status(self.release, &s)?)
                    }
                    Px4Topic::VehicleControlMode => {
                        Input::ControlMode(wire::decode_vehicle_control_mode(self.release, &s)?)
                    }
                    _ => Input::Ack(wire::decode_vehicle_command_ack(self.release, &s)?),
                });
            }
        }
        Ok(inputs)
    }
}

/// Why the start-up format check refused.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error(transparent)]
    Format(#[from] FormatError),
    #[error(
        "PX4 answered no message_format_request for {} within {:.0} s",
        messages.join(", "),
        timeout.as_secs_f64()
    )]
    Unanswered {
        messages: Vec<&'static str>,
        timeout: Duration,
    },
}

/// The start-up check that PX4 runs the layouts of the participant's release: a
/// message_format_request for each of [`format_check::CHECKED`], sent again every
/// [`format_check::RETRY`] (waited with `sleep`) until all are answered; each answer is
/// checked ([`format_check::check_response`]) and handed to `on_checked`. A mismatch, or
/// no answer within `timeout`, is the error naming the message. `dds` gives the
/// participant for each step; it is not held across `sleep`.
pub async fn check_formats<G, F>(
    mut dds: impl FnMut() -> G,
    timeout: Duration,
    mut sleep: impl FnMut(Duration) -> F,
    mut on_checked: impl FnMut(Px4Topic, &wire::FormatResponse),
) -> Result<(), CheckError>
where
    G: DerefMut<Target = Px4Dds>,
    F: Future<Output = ()>,
{
    let mut pending = format_check::CHECKED.to_vec();
    let start = Instant::now();
    while !pending.is_empty() {
        if start.elapsed() > timeout {
            return Err(CheckError::Unanswered {
                messages: pending.iter().map(|t| t.message()).collect(),
                timeout,
            });
        }
        let names: Vec<(Px4Topic, String)> = {
            let dds = dds();
            pending
                .iter()
                .map(|&t| dds.request_format(t).map(|n| (t, n)))
                .collect::<Result<_, _>>()?
        };
        sleep(format_check::RETRY).await;
        let mut dds = dds();
        let release = dds.release();
        for r in dds.format_responses()? {
            if let Some((topic, name)) = names.iter().find(|(_, n)| *n == r.topic_name) {
                format_check::check_response(release, topic.message(), name, &r)?;
                on_checked(*topic, &r);
                pending.retain(|t| t != topic);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The daemon may own the participant on its own thread.
    #[test]
    fn the_participant_can_move_to_another_thread() {
        fn send<T: Send>() {}
        send::<Px4Dds>();
    }

    #[test]
    fn qos_is_px4s_reader_qos() {
        let q = px4_qos(READER_DEPTH);
        assert_eq!(q.reliability(), Some(Reliability::BestEffort));
        assert_eq!(q.durability(), Some(Durability::Volatile));
        assert_eq!(q.history(), Some(History::KeepLast { depth: 16 }));
    }

    /// The daemon logs "DDS: {e}": the error itself must not say "DDS" again.
    #[test]
    fn errors_leave_the_side_to_the_caller() {
        let e = TransportError::Write {
            topic: "fmu/in/actuator_motors".into(),
            detail: "no route".into(),
        };
        assert_eq!(
            format!("DDS: {e}"),
            "DDS: writing fmu/in/actuator_motors: no route"
        );
    }
}
