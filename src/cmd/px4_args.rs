//! `--px4 mavlink|dds` and the DDS options, shared by `fly`, `sitl` and `demo`
//! (docs/px4.md).

use px4dds::Release;

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Px4Arg {
    /// MAVLink: heartbeats, COMMAND_LONG and the motor message of --output.
    Mavlink,
    /// uXRCE-DDS (PX4 v1.15+): VehicleCommand, OffboardControlMode, ActuatorMotors.
    Dds,
}

#[derive(clap::Args, Clone)]
pub struct Px4Args {
    /// How the flight side talks to PX4; sensors and mocap stay on MAVLink either way.
    #[arg(long, value_enum, default_value = "mavlink")]
    pub px4: Px4Arg,
    /// With --px4 dds: the DDS domain (PX4's UXRCE_DDS_DOM_ID).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub dds_domain: u16,
    /// With --px4 dds: PX4's topic namespace (rt/NS/fmu/...), none by default.
    #[arg(long, value_name = "NS")]
    pub dds_namespace: Option<String>,
    /// With --px4 dds: the PX4 release the vehicle runs (its message layouts and topic names).
    #[arg(long, value_name = "1.15|1.16|1.17|1.18", default_value = "1.16", value_parser = release)]
    pub px4_release: Release,
    /// With --px4 dds: DDS discovery and data also on the interface of this address
    /// (repeatable; 0.0.0.0: every interface). By default 127.0.0.1 only: PX4's agent runs
    /// beside the daemon, and nothing on another interface reaches the participant.
    #[arg(long, value_name = "ADDR")]
    pub dds_interface: Vec<std::net::IpAddr>,
}

fn release(s: &str) -> Result<Release, String> {
    s.parse().map_err(|e: px4dds::UnknownRelease| e.to_string())
}

impl Px4Args {
    /// The DDS options, with `--px4 dds`.
    pub fn dds(&self) -> Option<daemon::DdsOptions> {
        (self.px4 == Px4Arg::Dds).then(|| daemon::DdsOptions {
            domain: self.dds_domain,
            namespace: self.dds_namespace.clone(),
            release: self.px4_release,
            interfaces: self.dds_interface.clone(),
        })
    }

    /// The shim's DDS face options, with `--px4 dds`.
    pub fn sitl(
        &self,
        com_of_loss_t: std::time::Duration,
    ) -> Option<sitl::dds_face::DdsFaceOptions> {
        self.dds().map(|o| sitl::dds_face::DdsFaceOptions {
            domain: o.domain,
            namespace: o.namespace,
            release: o.release,
            interfaces: o.interfaces,
            com_of_loss_t,
        })
    }

    pub fn backend(&self) -> daemon::Px4Backend {
        match self.dds() {
            Some(o) => daemon::Px4Backend::Dds(o),
            None => daemon::Px4Backend::Mavlink,
        }
    }

    /// The same flags again, for a child process (`demo` starts `fly` and `sitl`).
    pub fn to_args(&self) -> Vec<String> {
        let Some(o) = self.dds() else {
            return Vec::new();
        };
        let mut a = vec![
            "--px4".into(),
            "dds".into(),
            "--dds-domain".into(),
            o.domain.to_string(),
            "--px4-release".into(),
            o.release.to_string(),
        ];
        for i in o.interfaces {
            a.extend(["--dds-interface".into(), i.to_string()]);
        }
        if let Some(ns) = o.namespace {
            a.extend(["--dds-namespace".into(), ns]);
        }
        a
    }
}
