//! Endpoint specs (`udpin

use super::*;

/// Index of a link in its hub (the order of the endpoint list given to [`Hub::open`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct LinkId(pub u16);

impl fmt::Display for LinkId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "link{}", self.0)
    }
}

/// Errors a caller of this module can act on.
#[derive(Debug, Error)]
pub enum LinkError {
    /// The endpoint text is malformed.
    #[error("bad endpoint `{spec}`: {reason}")]
    BadEndpoint {
        /// The text as given.
        spec: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A host name did not resolve.
    #[error("cannot resolve `{addr}`: {source}")]
    Resolve {
        /// host:port as given.
        addr: String,
        /// The resolver's error.
        #[source]
        source: std::io::Error,
    },
    /// A socket could not be bound (port in use, no such address, permission).
    #[error("cannot bind {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A serial port could not be opened.
    #[error("cannot open serial port {path}: {source}")]
    Serial {
        /// Device path.
        path: String,
        /// serialport's error.
        #[source]
        source: serialport::Error,
    },
    /// A targeted message whose target was never seen on any link.
    #[error("no route to {system}/{component}: not seen on any link yet")]
    NoRoute {
        /// Target system.
        system: SystemId,
        /// Target component (0 = any).
        component: ComponentId,
    },
    /// No link with this id in the hub.
    #[error("no such link {0}")]
    UnknownLink(LinkId),
    /// The hub has been shut down.
    #[error("the hub has shut down")]
    Closed,
    /// A signing key file (`--signing-key`, `,key=FILE`) cannot be used.
    #[error(transparent)]
    SigningKey(mavframe::KeyError),
}

/// Where an endpoint talks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// Bind here; reply to every peer heard from (until idle past the peer timeout).
    UdpIn(String),
    /// Send to this address (from an ephemeral port); accept what comes back.
    UdpOut(String),
    /// Listen here for any number of TCP clients.
    TcpIn(String),
    /// Connect here, reconnecting with backoff forever.
    TcpOut(String),
    /// A serial device at a baud rate (8N1, raw, no flow control).
    Serial {
        /// Device path, e.g. `/dev/ttyACM0`.
        path: String,
        /// Baud rate.
        baud: u32,
    },
}

/// One endpoint to open: where, and its optional MAVLink 2 signing.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EndpointSpec {
    /// Transport and address.
    pub endpoint: Endpoint,
    /// Signing for this link (sign outgoing / verify incoming); see [`signing::configure`].
    pub signing: Option<SigningSpec>,
    /// `,unsigned`: with signing, still accept unsigned frames (forged/replayed never pass).
    pub allow_unsigned: bool,
    /// `,key=FILE`: this link's own key (a flight controller set up with SETUP_SIGNING).
    pub key_file: Option<PathBuf>,
    /// `,pack` / `,pack=BYTES` (UDP only): the frames queued together go out several to a
    /// datagram of at most this many bytes (default [`PACK_DEFAULT`]), not one each. For peers
    /// that parse every frame of a datagram, as ArduPilot, PX4, MAVSDK, pymavlink,
    /// mavlink-router and this project's simulator do (docs/daemon.md lists where).
    pub pack: Option<usize>,
}

/// `,pack` without a size: under an Ethernet MTU's UDP payload (1472), with room to spare for
/// a tunnel's header.
pub const PACK_DEFAULT: usize = 1400;
/// The largest datagram `,pack=` may ask for: an IPv4 UDP payload's limit.
pub const PACK_MAX: usize = 65_507;
/// The smallest: one frame of the largest kind (MAVLink 2, 255 bytes of payload, signed).
pub const PACK_MIN: usize = crate::mavio::MAX_FRAME_LEN;

impl EndpointSpec {
    /// The same endpoint with signing turned on.
    pub fn with_signing(mut self, signing: SigningSpec) -> Self {
        self.signing = Some(signing);
        self
    }
}

impl fmt::Display for EndpointSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.endpoint {
            Endpoint::UdpIn(a) => write!(f, "udpin:{a}"),
            Endpoint::UdpOut(a) => write!(f, "udpout:{a}"),
            Endpoint::TcpIn(a) => write!(f, "tcpin:{a}"),
            Endpoint::TcpOut(a) => write!(f, "tcpout:{a}"),
            Endpoint::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
        }
    }
}

impl FromStr for EndpointSpec {
    type Err = LinkError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_endpoint(s)
    }
}

/// Parses `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpin:HOST:PORT`, `tcpout:HOST:PORT` or
/// `serial:PATH:BAUD` (IPv6 hosts in brackets: `udpin:[::1]:14550`). Port 0 asks the OS.
/// Options follow after commas, as in the simulator's specs: `,unsigned` (accept unsigned
/// frames on a signed link) and `,key=FILE` (this link's own signing key).
pub fn parse_endpoint(text: &str) -> Result<EndpointSpec, LinkError> {
    let bad = |reason: &str| LinkError::BadEndpoint {
        spec: text.to_string(),
        reason: reason.to_string(),
    };
    let mut parts = text.trim().split(',');
    let head = parts.next().unwrap_or_default();
    let mut allow_unsigned = false;
    let mut key_file = None;
    let mut pack = None;
    for opt in parts {
        match opt.trim().split_once('=') {
            None if opt.trim() == "unsigned" => allow_unsigned = true,
            None if opt.trim() == "pack" => pack = Some(PACK_DEFAULT),
            Some(("key", path)) if !path.trim().is_empty() => {
                key_file = Some(PathBuf::from(path.trim()));
            }
            Some(("pack", n)) => {
                let n = n
                    .trim()
                    .parse::<usize>()
                    .ok()
                    .filter(|n| (PACK_MIN..=PACK_MAX).contains(n))
                    .ok_or_else(|| {
                        bad(&format!(
                            "pack=`{n}`: a datagram size in bytes, {PACK_MIN}..={PACK_MAX}"
                        ))
                    })?;
                pack = Some(n);
            }
            _ => {
                return Err(bad(&format!(
                    "unknown option `{opt}` (unsigned, key=FILE, pack, pack=BYTES)"
                )))
            }
        }
    }
    let (scheme, rest) = head
        .split_once(':')
        .ok_or_else(|| bad("expected KIND:ADDRESS, e.g. udpin:0.0.0.0:14550"))?;
    let host_port = |rest: &str| -> Result<String, LinkError> {
        let (host, port) = rest
            .rsplit_once(':')
            .ok_or_else(|| bad("expected HOST:PORT"))?;
        if host.is_empty() {
            return Err(bad("missing host (use 0.0.0.0 to listen everywhere)"));
        }
        if host.contains(':') && !(host.starts_with('[') && host.ends_with(']')) {
            return Err(bad("IPv6 hosts go in brackets, e.g. [::1]:14550"));
        }
        port.parse::<u16>()
            .map_err(|_| bad(&format!("port `{port}` is not a number in 0..=65535")))?;
        Ok(rest.to_string())
    };
    let endpoint = match scheme.to_ascii_lowercase().as_str() {
        "udpin" => Endpoint::UdpIn(host_port(rest)?),
        "udpout" | "udp" => Endpoint::UdpOut(host_port(rest)?),
        "tcpin" => Endpoint::TcpIn(host_port(rest)?),
        "tcpout" | "tcp" => Endpoint::TcpOut(host_port(rest)?),
        "serial" => {
            let (path, baud) = rest
                .rsplit_once(':')
                .ok_or_else(|| bad("expected serial:PATH:BAUD"))?;
            if path.is_empty() {
                return Err(bad("missing device path"));
            }
            let baud = baud
                .parse::<u32>()
                .ok()
                .filter(|&b| b > 0)
                .ok_or_else(|| bad(&format!("baud `{baud}` is not a positive number")))?;
            Endpoint::Serial {
                path: path.to_string(),
                baud,
            }
        }
        other => {
            return Err(bad(&format!(
                "unknown kind `{other}` (udpin, udpout, tcpin, tcpout, serial)"
            )))
        }
    };
    if pack.is_some() && !matches!(endpoint, Endpoint::UdpIn(_) | Endpoint::UdpOut(_)) {
        return Err(bad(
            "pack is for UDP links (a stream already carries frames back to back)",
        ));
    }
    if let Endpoint::UdpOut(a) | Endpoint::TcpOut(a) = &endpoint {
        if a.ends_with(":0") {
            return Err(bad("cannot send to port 0"));
        }
    }
    Ok(EndpointSpec {
        endpoint,
        signing: None,
        allow_unsigned,
        key_file,
        pack,
    })
}
