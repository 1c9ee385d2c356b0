//! The run's endpoints: which to open (the mission's vehicle links, `--link`, `--gcs`), and
//! the readiness lines printed once they are open.

use std::io::Write as _;
use std::net::SocketAddr;

use crate::link::{self, Endpoint, EndpointSpec, Hub};
use crate::mission::Mission;

use super::RunError;

/// Role of an opened endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Towards the vehicles.
    Vehicle,
    /// Towards a ground station.
    Gcs,
}

/// One opened endpoint, as announced on stdout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BoundEndpoint {
    /// Vehicle or GCS side.
    pub role: Role,
    /// Hub link index.
    pub link: u16,
    /// Kind (`udpin`, `udpout`, `tcpin`, `tcpout`, `serial`).
    pub kind: &'static str,
    /// Bound local address (the OS-chosen port for port 0), when the endpoint binds.
    pub local: Option<SocketAddr>,
    /// The endpoint as given.
    pub spec: String,
}

impl std::fmt::Display for BoundEndpoint {
    /// `link 0 udpin 127.0.0.1:41234`, `gcs 1 udpin 127.0.0.1:41235`,
    /// `link 2 tcpout 127.0.0.1:5760` (no local address: the target is shown).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let role = match self.role {
            Role::Vehicle => "link",
            Role::Gcs => "gcs",
        };
        match self.local {
            Some(a) if self.kind != "udpout" => write!(f, "{role} {} {} {a}", self.link, self.kind),
            _ => {
                let target = self.spec.split_once(':').map_or("", |(_, t)| t);
                write!(f, "{role} {} {} {target}", self.link, self.kind)
            }
        }
    }
}

fn endpoint_kind(e: &Endpoint) -> &'static str {
    match e {
        Endpoint::UdpIn(_) => "udpin",
        Endpoint::UdpOut(_) => "udpout",
        Endpoint::TcpIn(_) => "tcpin",
        Endpoint::TcpOut(_) => "tcpout",
        Endpoint::Serial { .. } => "serial",
    }
}

fn parse(spec: &str, what: &str) -> Result<EndpointSpec, RunError> {
    link::parse_endpoint(spec).map_err(|e| RunError::BadInput(format!("{what}: {e}")))
}

/// The endpoints to open, in hub order, with their roles: each flown vehicle's own link
/// (once; `only` empty: every vehicle), the shared `--link` ones, then the `--gcs` ones.
pub(crate) fn endpoints(
    m: &Mission,
    only: &[u8],
    links: &[String],
    gcs: &[String],
) -> Result<Vec<(EndpointSpec, Role)>, RunError> {
    let mut vehicle_specs: Vec<&String> = Vec::new();
    for (i, v) in m.vehicles.iter().enumerate() {
        if !only.is_empty() && !only.contains(&v.id.0) {
            continue; // another companion's link
        }
        if let Some(l) = &v.link {
            parse(l, &format!("vehicle[{i}].link"))?;
            if !vehicle_specs.contains(&l) {
                vehicle_specs.push(l);
            }
        }
    }
    for l in links {
        parse(l, "--link")?;
        if !vehicle_specs.contains(&l) {
            vehicle_specs.push(l);
        }
    }
    if vehicle_specs.is_empty() {
        return Err(RunError::BadInput(
            "no vehicle link: give the mission's vehicles a `link` or pass --link SPEC".into(),
        ));
    }
    let mut out = Vec::new();
    for l in vehicle_specs {
        out.push((parse(l, "link")?, Role::Vehicle));
    }
    for g in gcs {
        out.push((parse(g, "--gcs")?, Role::Gcs));
    }
    Ok(out)
}

/// Sets up MAVLink 2 signing on every endpoint from the `--signing-key` file (none: the
/// endpoints' own `,key=` options only).
pub(crate) fn sign(
    specs: &mut [EndpointSpec],
    key_file: Option<&std::path::Path>,
) -> Result<(), RunError> {
    let key = key_file
        .map(crate::mavio::SigningKey::load)
        .transpose()
        .map_err(|e| RunError::BadInput(e.to_string()))?;
    crate::link::signing::configure(specs, key.as_ref())
        .map_err(|e| RunError::BadInput(e.to_string()))
}

/// The hub's links as opened, with the roles they were opened for.
pub(crate) fn bound(hub: &Hub, roles: &[Role]) -> Vec<BoundEndpoint> {
    hub.links()
        .into_iter()
        .zip(roles)
        .map(|(l, role)| BoundEndpoint {
            role: *role,
            link: l.id.0,
            kind: endpoint_kind(&l.spec.endpoint),
            local: l.local_addr,
            spec: l.spec.to_string(),
        })
        .collect()
}

/// Prints one line per endpoint and then `ready` on stdout.
pub(crate) fn announce(bound: &[BoundEndpoint]) {
    let mut out = String::new();
    for b in bound {
        out.push_str(&format!("{b}\n"));
    }
    out.push_str("ready\n");
    let mut stdout = std::io::stdout().lock();
    // A closed stdout must not stop the daemon.
    let _ = stdout
        .write_all(out.as_bytes())
        .and_then(|()| stdout.flush());
}
