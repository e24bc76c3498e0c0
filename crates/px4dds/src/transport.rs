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
//! rustdds (its own threads send it), [`Px4Dds::poll`] drains what has arrived, and the
//! waker given to [`Px4Dds::wake_on_arrival`] says when there is something to drain (from
//! rustdds' receive thread, the moment a sample reaches a drained reader). The daemon
//! calls them from its control loop. Samples are raw CDR (see [`crate::wire`]);
//! the rustdds adapters below only strip and add the encapsulation header.
//! [`check_formats`], the start-up format check, waits between its rounds on the
//! caller's sleep (async, so a shared participant stays free meanwhile).

use std::collections::HashMap;
use std::future::Future;
use std::net::IpAddr;
use std::ops::DerefMut;
use std::pin::Pin;
use std::task::{Context, Poll, Waker};
use std::time::{Duration, Instant};

use futures_core::Stream;

use rustdds::bytes::Bytes;
use rustdds::no_key::{
    DataReaderStream, DataWriter, Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter,
};
use rustdds::policy::{Durability, History, Reliability};
use rustdds::{
    DataWriterStatus, DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder,
    RTPSEntity, RepresentationIdentifier, StatusEvented, TopicKind,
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
    /// Interfaces to use for discovery and multicast (e.g. 127.0.0.1 only, the daemon's
    /// default: [`only_networks`]); all when empty. rustdds announces and joins
    /// multicast only on these, but binds its unicast sockets to every address: a
    /// participant elsewhere is not discovered and gets no locator to send to, but a
    /// hand-made RTPS datagram to the port is still read (docs/security.md).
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

/// `DdsConfig::only_networks` for a participant on 127.0.0.1 and `extra` (an
/// unspecified address, 0.0.0.0 or ::, means every interface: empty).
pub fn only_networks(extra: &[IpAddr]) -> Vec<IpAddr> {
    if extra.iter().any(|a| a.is_unspecified()) {
        return Vec::new();
    }
    let mut nets = vec![IpAddr::V4(std::net::Ipv4Addr::LOCALHOST)];
    nets.extend(
        extra
            .iter()
            .filter(|a| !nets.contains(a))
            .copied()
            .collect::<Vec<_>>(),
    );
    nets
}

/// `only_networks` for the log: "127.0.0.1 only", "127.0.0.1, 10.0.0.2", "every interface".
pub fn describe_networks(only_networks: &[IpAddr]) -> String {
    match only_networks {
        [] => "every interface".into(),
        [one] => format!("{one} only"),
        many => many
            .iter()
            .map(|a| a.to_string())
            .collect::<Vec<_>>()
            .join(", "),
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
    /// The readers, as rustdds' sample streams: polled with [`Self::waker`], a reader
    /// that runs dry keeps the waker and rustdds wakes it at the next sample.
    readers: Vec<(Px4Topic, DataReaderStream<Payload, RawCdr>)>,
    /// Woken when a drained reader gets a sample ([`Px4Dds::wake_on_arrival`]).
    waker: Waker,
    /// Matched readers of the heartbeat writer, as last reported by rustdds.
    heartbeat_readers: i32,
    /// The only participant whose samples are read, once pinned ([`Px4Dds::pin`]).
    agent: Option<Participant>,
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
            readers.push((t, r.async_sample_stream()));
        }
        Ok(Self {
            release: config.release,
            namespace: config.namespace.clone(),
            writers,
            readers,
            waker: Waker::noop().clone(),
            heartbeat_readers: 0,
            agent: None,
            _participant: participant,
        })
    }

    pub fn release(&self) -> Release {
        self.release
    }

    /// From now on `waker` is woken, from rustdds' receive thread, when a sample reaches
    /// a reader that a [`Px4Dds::take`] or [`Px4Dds::poll`] left empty: a receive loop
    /// sleeps until then instead of polling on a timer (one waker per participant; the
    /// last one given wins).
    pub fn wake_on_arrival(&mut self, waker: Waker) {
        self.waker = waker;
    }

    /// This participant's id (its GUID prefix), as others see it on its samples.
    pub fn id(&self) -> Participant {
        Participant(
            self._participant
                .guid()
                .prefix
                .as_ref()
                .try_into()
                .unwrap_or_default(),
        )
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

    /// The message_format_response samples that have arrived and decode, with the
    /// participant that wrote each; one that does not decode is dropped (a stranger's, or
    /// another release's: the check waits for a good answer).
    pub fn format_responses(
        &mut self,
    ) -> Result<Vec<(Participant, wire::FormatResponse)>, TransportError> {
        let release = self.release;
        let taken = self.take(Px4Topic::MessageFormatResponse)?;
        Ok(taken
            .samples
            .iter()
            .filter_map(|s| {
                wire::decode_message_format_response(release, &s.bytes)
                    .ok()
                    .map(|r| (s.from, r))
            })
            .collect())
    }

    /// Every sample that has arrived on `topic` since the last call, header included,
    /// with its writer's participant; a sample rustdds could not read (another
    /// encapsulation) is in `unreadable`, and the ones after it are still taken.
    pub fn take(&mut self, topic: Px4Topic) -> Result<Taken, TransportError> {
        let name = self.topic_name(topic);
        let reader = self
            .readers
            .iter_mut()
            .find(|(t, _)| *t == topic)
            .map(|(_, r)| r)
            .ok_or(TransportError::NotRead(topic))?;
        let mut out = Taken::default();
        let mut cx = Context::from_waker(&self.waker);
        // rustdds moves past a sample it cannot read, so the loop ends; the bound keeps
        // one poll short whatever arrives. Pending: drained, the waker kept by rustdds.
        for _ in 0..MAX_TAKE {
            match Pin::new(&mut *reader).poll_next(&mut cx) {
                Poll::Ready(Some(Ok(s))) => {
                    let prefix = s.sample_info().writer_guid().prefix;
                    let from = Participant(prefix.as_ref().try_into().unwrap_or_default());
                    let mut bytes = CDR_LE_HEADER.to_vec();
                    bytes.extend_from_slice(&s.into_value().0);
                    out.samples.push(Received { from, bytes });
                }
                Poll::Ready(None) | Poll::Pending => break,
                Poll::Ready(Some(Err(e))) => out.unreadable.push(TransportError::Read {
                    topic: name.clone(),
                    detail: e.to_string(),
                }),
            }
        }
        Ok(out)
    }

    /// Accepts PX4's samples only from `agent`'s writers from now on (the participant
    /// that answered the format check: PX4's agent). Until pinned, every writer is read.
    pub fn pin(&mut self, agent: Participant) {
        self.agent = Some(agent);
    }

    /// The participant samples are accepted from, once pinned.
    pub fn agent(&self) -> Option<Participant> {
        self.agent
    }

    /// The gate's inputs that have arrived: a change in whether PX4's reader of the
    /// heartbeat is matched, then vehicle_status, vehicle_control_mode and
    /// vehicle_command_ack samples, decoded, in topic order. Nothing that arrives is
    /// fatal: a sample that does not decode is dropped and its error listed in
    /// [`Polled::bad`] (a layout mismatch is the start-up check's to refuse), and once
    /// [`Px4Dds::pin`]ned, a sample from another participant is dropped and listed in
    /// [`Polled::strangers`].
    pub fn poll(&mut self) -> Polled {
        let mut polled = Polled::default();
        let heartbeat = self.writers.get(&Px4Topic::OffboardControlMode);
        while let Some(status) = heartbeat.and_then(|h| h.try_recv_status()) {
            if let DataWriterStatus::PublicationMatched { current, .. } = status {
                let was = self.heartbeat_readers > 0;
                self.heartbeat_readers = current.count();
                if was != (self.heartbeat_readers > 0) {
                    polled
                        .inputs
                        .push(Input::HeartbeatMatched(self.heartbeat_readers > 0));
                }
            }
        }
        let release = self.release;
        for topic in [
            Px4Topic::VehicleStatus,
            Px4Topic::VehicleControlMode,
            Px4Topic::VehicleCommandAck,
        ] {
            let Ok(taken) = self.take(topic) else {
                continue; // not read by this participant
            };
            polled.bad.extend(taken.unreadable);
            for s in taken.samples {
                if self.agent.is_some_and(|a| a != s.from) {
                    polled.strangers.push((topic, s.from));
                    continue;
                }
                let input = match topic {
                    Px4Topic::VehicleStatus => {
                        wire::decode_vehicle_status(release, &s.bytes).map(Input::Status)
                    }
                    Px4Topic::VehicleControlMode => {
                        wire::decode_vehicle_control_mode(release, &s.bytes).map(Input::ControlMode)
                    }
                    _ => wire::decode_vehicle_command_ack(release, &s.bytes).map(Input::Ack),
                };
                match input {
                    Ok(i) => polled.inputs.push(i),
                    Err(e) => polled.bad.push(e.into()),
                }
            }
        }
        polled
    }
}

/// A waker that calls `wake`, from whichever thread wakes it: what a receive loop gives
/// [`Px4Dds::wake_on_arrival`] (e.g. a call that notifies the loop's task).
pub fn waker_calling(wake: impl Fn() + Send + Sync + 'static) -> Waker {
    struct Calls<F>(F);
    impl<F: Fn() + Send + Sync + 'static> std::task::Wake for Calls<F> {
        fn wake(self: std::sync::Arc<Self>) {
            (self.0)()
        }
        fn wake_by_ref(self: &std::sync::Arc<Self>) {
            (self.0)()
        }
    }
    Waker::from(std::sync::Arc::new(Calls(wake)))
}

/// At most this many samples per topic and poll.
const MAX_TAKE: usize = 1024;

/// A DDS participant, by its GUID prefix (the 12 bytes every one of its writers'
/// GUIDs begins with).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Participant(pub [u8; 12]);

impl std::fmt::Display for Participant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (k, b) in self.0.iter().enumerate() {
            if k > 0 && k % 4 == 0 {
                f.write_str(".")?;
            }
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

/// One sample as it arrived: the encapsulation header and CDR, and who wrote it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Received {
    pub from: Participant,
    pub bytes: Vec<u8>,
}

/// What [`Px4Dds::take`] found on one topic.
#[derive(Debug, Default)]
pub struct Taken {
    pub samples: Vec<Received>,
    /// Samples rustdds could not read, dropped.
    pub unreadable: Vec<TransportError>,
}

/// What [`Px4Dds::poll`] found.
#[derive(Debug, Default)]
pub struct Polled {
    pub inputs: Vec<Input<'static>>,
    /// Samples that did not decode (or could not be read), dropped.
    pub bad: Vec<TransportError>,
    /// Samples from another participant than the pinned agent, dropped: topic, writer.
    pub strangers: Vec<(Px4Topic, Participant)>,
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
    #[error(
        "two participants answer PX4's message_format_request: {agent} and {other} (a second \
         agent or a stranger on the domain; only one may speak for PX4)"
    )]
    SecondAgent {
        agent: Participant,
        other: Participant,
    },
}

/// The start-up check that PX4 runs the layouts of the participant's release: a
/// message_format_request for each of [`format_check::CHECKED`], sent again every
/// [`format_check::RETRY`] (waited with `sleep`) until all are answered; each answer is
/// checked ([`format_check::check_response`]) and handed to `on_checked`. A mismatch, or
/// no answer within `timeout`, is the error naming the message. The participant of the
/// first answer is pinned ([`Px4Dds::pin`]: PX4's agent, the only one that answers for
/// PX4); an answer from a second participant refuses. `dds` gives the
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
        for (from, r) in dds.format_responses()? {
            if let Some((topic, name)) = names.iter().find(|(_, n)| *n == r.topic_name) {
                match dds.agent() {
                    Some(agent) if agent != from => {
                        return Err(CheckError::SecondAgent { agent, other: from });
                    }
                    Some(_) => {}
                    None => dds.pin(from),
                }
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

    #[test]
    fn loopback_by_default_widened_by_address() {
        let lo: IpAddr = std::net::Ipv4Addr::LOCALHOST.into();
        let eth: IpAddr = "10.0.0.2".parse().unwrap();
        assert_eq!(only_networks(&[]), [lo]);
        assert_eq!(only_networks(&[eth, lo]), [lo, eth]);
        assert!(only_networks(&["0.0.0.0".parse().unwrap()]).is_empty());
        assert_eq!(describe_networks(&only_networks(&[])), "127.0.0.1 only");
        assert_eq!(describe_networks(&[]), "every interface");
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
