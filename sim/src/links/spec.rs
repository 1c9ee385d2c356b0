//! Endpoint specs (`--link udpout:HOST:PORT,loss=0.1`) and where an opened link really is.

use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::Arc;

use super::faults::{parse_delay_ms, parse_prob, FaultOverrides};
use crate::mavio::SimSigning;

/// Why an endpoint spec was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SpecError {
    #[error("unknown endpoint {0:?} (expected udpout:HOST:PORT, udpin:HOST:PORT, tcpin:HOST:PORT or serial-pty[:SYMLINK])")]
    UnknownKind(String),
    #[error("bad address {0:?} (expected IP:PORT, e.g. 127.0.0.1:14550)")]
    BadAddress(String),
    #[error("bad link option {0:?} (expected loss=P, dup=P, corrupt=P, delay=MS, jitter=MS or, for udpout, from=IP:PORT)")]
    BadOption(String),
    #[error("{name} must be a probability in [0, 1], got {value}")]
    BadProbability { name: &'static str, value: String },
    #[error("delay must be a number of milliseconds >= 0, got {0:?}")]
    BadDelay(String),
}

/// Why an endpoint could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot bind {addr}: {source}")]
    Bind { addr: SocketAddr, source: io::Error },
    #[error("cannot open a pseudo-terminal: {0}")]
    Pty(String),
    #[error("cannot create symlink {path}: {reason}")]
    Symlink { path: PathBuf, reason: String },
}

/// Which transport, and where.
#[derive(Debug, Clone, PartialEq)]
pub enum EndpointKind {
    UdpOut {
        target: SocketAddr,
        bind: Option<SocketAddr>,
    },
    UdpIn {
        bind: SocketAddr,
    },
    TcpIn {
        bind: SocketAddr,
    },
    SerialPty {
        symlink: Option<PathBuf>,
    },
}

/// A parsed `--link` spec.
#[derive(Debug, Clone, PartialEq)]
pub struct EndpointSpec {
    pub kind: EndpointKind,
    pub faults: FaultOverrides,
    /// The signing store the link shares with the simulator's other links (`None`: a store
    /// of its own, without a key until SETUP_SIGNING).
    pub signing: Option<Arc<SimSigning>>,
}

fn parse_addr(s: &str) -> Result<SocketAddr, SpecError> {
    let s2 = s
        .strip_prefix("localhost:")
        .map(|p| format!("127.0.0.1:{p}"))
        .unwrap_or_else(|| s.to_string());
    s2.parse().map_err(|_| SpecError::BadAddress(s.to_string()))
}

impl FromStr for EndpointSpec {
    type Err = SpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut parts = s.split(',');
        let head = parts.next().unwrap_or_default().trim();
        let mut faults = FaultOverrides::default();
        let mut from = None;
        for opt in parts {
            let (k, v) = opt
                .split_once('=')
                .ok_or_else(|| SpecError::BadOption(opt.to_string()))?;
            match k.trim() {
                "loss" => faults.loss = Some(parse_prob("loss", v.trim())?),
                "dup" => faults.dup = Some(parse_prob("dup", v.trim())?),
                "corrupt" => faults.corrupt = Some(parse_prob("corrupt", v.trim())?),
                "delay" => faults.delay = Some(parse_delay_ms(v.trim())?),
                "jitter" => faults.jitter = Some(parse_delay_ms(v.trim())?),
                "from" => from = Some(parse_addr(v.trim())?),
                _ => return Err(SpecError::BadOption(opt.to_string())),
            }
        }
        let kind = if let Some(a) = head.strip_prefix("udpout:") {
            EndpointKind::UdpOut {
                target: parse_addr(a)?,
                bind: from,
            }
        } else if let Some(a) = head.strip_prefix("udpin:") {
            EndpointKind::UdpIn {
                bind: parse_addr(a)?,
            }
        } else if let Some(a) = head.strip_prefix("tcpin:") {
            EndpointKind::TcpIn {
                bind: parse_addr(a)?,
            }
        } else if head == "serial-pty" {
            EndpointKind::SerialPty { symlink: None }
        } else if let Some(p) = head.strip_prefix("serial-pty:") {
            if p.is_empty() {
                return Err(SpecError::UnknownKind(s.to_string()));
            }
            EndpointKind::SerialPty {
                symlink: Some(PathBuf::from(p)),
            }
        } else {
            return Err(SpecError::UnknownKind(s.to_string()));
        };
        if from.is_some() && !matches!(kind, EndpointKind::UdpOut { .. }) {
            return Err(SpecError::BadOption("from= (only for udpout)".to_string()));
        }
        Ok(EndpointSpec {
            kind,
            faults,
            signing: None,
        })
    }
}

/// Where an open link actually is (after port 0 was resolved and the pty opened).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkAddr {
    UdpOut {
        local: SocketAddr,
        target: SocketAddr,
    },
    UdpIn {
        local: SocketAddr,
    },
    TcpIn {
        local: SocketAddr,
    },
    Pty {
        path: PathBuf,
        symlink: Option<PathBuf>,
    },
}

impl fmt::Display for LinkAddr {
    /// The readiness-line wording: `listening tcp 127.0.0.1:5760`, `sending udp 127.0.0.1:14540
    /// from 127.0.0.1:14580`, `listening udp 127.0.0.1:9000`, `serial-pty: /dev/pts/3`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkAddr::UdpOut { local, target } => write!(f, "sending udp {target} from {local}"),
            LinkAddr::UdpIn { local } => write!(f, "listening udp {local}"),
            LinkAddr::TcpIn { local } => write!(f, "listening tcp {local}"),
            LinkAddr::Pty { path, symlink } => {
                write!(f, "serial-pty: {}", path.display())?;
                if let Some(s) = symlink {
                    write!(f, " symlink {}", s.display())?;
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn specs_parse() {
        let s: EndpointSpec = "udpout:127.0.0.1:14540,from=127.0.0.1:14580"
            .parse()
            .unwrap();
        assert_eq!(
            s.kind,
            EndpointKind::UdpOut {
                target: "127.0.0.1:14540".parse().unwrap(),
                bind: Some("127.0.0.1:14580".parse().unwrap())
            }
        );
        let s: EndpointSpec = "tcpin:127.0.0.1:0,loss=0.5,delay=20".parse().unwrap();
        assert_eq!(s.faults.loss, Some(0.5));
        assert_eq!(s.faults.delay, Some(Duration::from_millis(20)));
        let s: EndpointSpec = "serial-pty:/tmp/x".parse().unwrap();
        assert_eq!(
            s.kind,
            EndpointKind::SerialPty {
                symlink: Some("/tmp/x".into())
            }
        );
        assert!(matches!(
            "udpin:localhost:9".parse::<EndpointSpec>().unwrap().kind,
            EndpointKind::UdpIn { .. }
        ));
    }

    #[test]
    fn bad_specs_are_clear_errors() {
        assert!(matches!(
            "tcp:127.0.0.1:1".parse::<EndpointSpec>(),
            Err(SpecError::UnknownKind(_))
        ));
        assert!(matches!(
            "tcpin:nowhere".parse::<EndpointSpec>(),
            Err(SpecError::BadAddress(_))
        ));
        assert!(matches!(
            "tcpin:127.0.0.1:1,loss=2".parse::<EndpointSpec>(),
            Err(SpecError::BadProbability { .. })
        ));
        assert!(matches!(
            "tcpin:127.0.0.1:1,delay=-1".parse::<EndpointSpec>(),
            Err(SpecError::BadDelay(_))
        ));
        assert!(matches!(
            "tcpin:127.0.0.1:1,from=127.0.0.1:2".parse::<EndpointSpec>(),
            Err(SpecError::BadOption(_))
        ));
        assert!(matches!(
            "tcpin:127.0.0.1:1,bogus".parse::<EndpointSpec>(),
            Err(SpecError::BadOption(_))
        ));
    }
}
