//! Signing policy of the hub's links: which key each link uses, and the report of refused
//! frames.
//!
//! With a key (`--signing-key FILE`, or `,key=FILE` on one endpoint), a link signs every frame
//! it sends (the daemon's own and forwarded ones) and accepts only frames signed with that key
//! and newer than their stream's last (`,unsigned` lets unsigned frames in; forged and replayed
//! ones never pass). Refused frames never reach the router: they are not forwarded, not
//! answered and do not make a peer known. They are counted per link and reported at most once
//! per [`REPORT_EVERY`] while they keep coming: one log warning and one STATUSTEXT to every
//! link, so an operator sees an attack or a misconfigured ground station without a flood.

use std::sync::Arc;
use std::time::Duration;

use tokio::time::Instant;

use super::{EndpointSpec, HubHandle, HubInner, LinkError, LinkId, LinkStatsSnapshot};
use crate::mavio::{dialect, MavMessage, SigningKey, SigningSpec};

/// Shortest time between two reports of one link's refused frames.
pub const REPORT_EVERY: Duration = Duration::from_secs(5);
/// How often the counters are looked at (the delay of the first report of a burst).
const POLL: Duration = Duration::from_secs(1);

/// Gives every endpoint its signing: its own `,key=FILE`, else `default` (the
/// `--signing-key`), else none. The link id in our signatures is the endpoint's index (mod
/// 256). A key file that cannot be used is an error naming the file.
pub fn configure(
    specs: &mut [EndpointSpec],
    default: Option<&SigningKey>,
) -> Result<(), LinkError> {
    for (i, spec) in specs.iter_mut().enumerate() {
        let key = match &spec.key_file {
            Some(path) => Some(SigningKey::load(path).map_err(LinkError::SigningKey)?),
            None => default.cloned(),
        };
        spec.signing = key.map(|key| SigningSpec {
            key,
            link_id: (i % 256) as u8,
            sign_outgoing: true,
            allow_unsigned: spec.allow_unsigned,
        });
    }
    Ok(())
}

/// Refused-frame counters of one link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Refused {
    unsigned: u64,
    bad: u64,
    replays: u64,
}

impl Refused {
    fn of(s: &LinkStatsSnapshot) -> Self {
        Self {
            unsigned: s.unsigned_rejects,
            bad: s.bad_signatures,
            replays: s.replays,
        }
    }

    fn since(&self, o: &Refused) -> Refused {
        Refused {
            unsigned: self.unsigned.saturating_sub(o.unsigned),
            bad: self.bad.saturating_sub(o.bad),
            replays: self.replays.saturating_sub(o.replays),
        }
    }

    fn any(&self) -> bool {
        self.unsigned + self.bad + self.replays > 0
    }
}

/// The STATUSTEXT of one report (at most 50 characters, the field's size).
fn report_text(link: LinkId, d: &Refused) -> String {
    let mut t = format!(
        "{link} refused {} unsigned {} badsig {} replay",
        d.unsigned, d.bad, d.replays
    );
    t.truncate(50);
    t
}

fn statustext(text: &str) -> MavMessage {
    MavMessage::STATUSTEXT(dialect::STATUSTEXT_DATA {
        severity: dialect::MavSeverity::MAV_SEVERITY_WARNING,
        text: text.into(),
        ..Default::default()
    })
}

/// The report task: runs until the hub shuts down (it is aborted with the other tasks).
pub(super) async fn report_refused(inner: Arc<HubInner>) {
    let hub = HubHandle {
        inner: inner.clone(),
    };
    let n = inner.links.len();
    let mut reported = vec![Refused::default(); n];
    let mut last: Vec<Option<Instant>> = vec![None; n];
    let mut tick = tokio::time::interval(POLL);
    loop {
        tick.tick().await;
        for (i, slot) in inner.links.iter().enumerate() {
            let now = Refused::of(&slot.info.stats.snapshot());
            let delta = now.since(&reported[i]);
            let quiet = last[i].is_none_or(|t| t.elapsed() >= REPORT_EVERY);
            if !delta.any() || !quiet {
                continue;
            }
            let id = slot.info.id;
            tracing::warn!(
                link = %id,
                endpoint = %slot.info.spec,
                unsigned = delta.unsigned,
                bad_signature = delta.bad,
                replayed = delta.replays,
                "frames refused by signing (dropped, not routed, not answered)"
            );
            // Nobody to tell is not an error: the log has it.
            let _ = hub.broadcast(&statustext(&report_text(id, &delta)));
            reported[i] = now;
            last[i] = Some(Instant::now());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::parse_endpoint;

    #[test]
    fn report_fits_a_statustext() {
        let d = Refused {
            unsigned: u64::MAX,
            bad: u64::MAX,
            replays: u64::MAX,
        };
        assert!(report_text(LinkId(65535), &d).len() <= 50);
        let t = report_text(
            LinkId(1),
            &Refused {
                unsigned: 12,
                bad: 3,
                replays: 1,
            },
        );
        assert_eq!(t, "link1 refused 12 unsigned 3 badsig 1 replay");
    }

    #[test]
    fn default_key_goes_everywhere_unless_a_link_has_its_own() {
        let mut specs = vec![
            parse_endpoint("tcpout:127.0.0.1:5760").expect("valid"),
            parse_endpoint("udpin:0.0.0.0:14550,unsigned").expect("valid"),
        ];
        configure(&mut specs, None).expect("no key files");
        assert!(specs.iter().all(|s| s.signing.is_none()));
        let key = SigningKey::from_passphrase("abc").expect("valid");
        configure(&mut specs, Some(&key)).expect("no key files");
        let s0 = specs[0].signing.as_ref().expect("signed");
        let s1 = specs[1].signing.as_ref().expect("signed");
        assert_eq!((s0.link_id, s0.allow_unsigned, &s0.key), (0, false, &key));
        assert_eq!((s1.link_id, s1.allow_unsigned), (1, true));
        let mut bad = vec![parse_endpoint("tcpin:127.0.0.1:0,key=/nonexistent/k").expect("valid")];
        let e = configure(&mut bad, Some(&key)).expect_err("missing key file");
        assert!(e.to_string().contains("/nonexistent/k"), "{e}");
    }
}
