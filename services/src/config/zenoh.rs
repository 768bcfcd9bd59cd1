//! `[zenoh]`: how a process reaches other hosts. Explicit endpoints only, multicast scouting
//! off, a namespace that keeps one run's keys apart from another's, and a short lease so
//! that a hung peer is noticed within about a second.

use serde::{Deserialize, Serialize};

/// The one transport the build carries.
const ENDPOINT_PREFIX: &str = "tcp/";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohSection {
    /// Prefix of every key: sessions in different namespaces never see each other.
    pub namespace: String,
    /// Endpoints this session listens on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Endpoints this session connects to.
    pub connect: Vec<String>,
    /// How long a silent peer counts as alive (ms).
    pub lease_ms: u64,
    /// How long a request may take before it is sent elsewhere (s).
    pub request_timeout_s: f64,
    /// How long to wait for a peer (a worker, a remote service) to appear (s).
    pub wait_s: f64,
}

impl Default for ZenohSection {
    fn default() -> Self {
        ZenohSection {
            namespace: "it2track".into(),
            listen: Vec::new(),
            connect: Vec::new(),
            lease_ms: 1000,
            request_timeout_s: 120.0,
            wait_s: 10.0,
        }
    }
}

impl ZenohSection {
    /// The first problem, as (key, problem).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let ns = &self.namespace;
        if ns.is_empty()
            || ns.starts_with('/')
            || ns.ends_with('/')
            || ns.contains("//")
            || ns.contains(['*', '$', '?', '#'])
        {
            return Err((
                "namespace",
                format!("{ns:?} is not a key: non-empty, no wildcards (* $ ? #), no leading, trailing or double '/'"),
            ));
        }
        for (key, endpoints) in [("listen", &self.listen), ("connect", &self.connect)] {
            if let Some(bad) = endpoints.iter().find(|e| !is_tcp_endpoint(e)) {
                return Err((
                    key,
                    format!("{bad:?} is not an endpoint of the form tcp/HOST:PORT (only TCP is built in)"),
                ));
            }
        }
        if !(100..=60_000).contains(&self.lease_ms) {
            return Err((
                "lease_ms",
                format!("must be from 100 to 60,000 ms (got {})", self.lease_ms),
            ));
        }
        for (key, value) in [
            ("request_timeout_s", self.request_timeout_s),
            ("wait_s", self.wait_s),
        ] {
            if !(value > 0.0 && value <= 86_400.0) {
                return Err((
                    key,
                    format!("must be above 0 and at most 86,400 s (got {value})"),
                ));
            }
        }
        Ok(())
    }
}

/// `tcp/HOST:PORT` with a port number.
pub fn is_tcp_endpoint(endpoint: &str) -> bool {
    endpoint
        .strip_prefix(ENDPOINT_PREFIX)
        .and_then(|rest| rest.rsplit_once(':'))
        .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok())
}

/// Whether `id` can be one chunk of a key: 1 to 64 letters, digits, `-` and `_`.
pub fn is_key_chunk(id: &str) -> bool {
    (1..=64).contains(&id.len())
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_endpoints_are_checked() {
        assert_eq!(ZenohSection::default().validate(), Ok(()));
        assert!(is_tcp_endpoint("tcp/127.0.0.1:7447"));
        assert!(is_tcp_endpoint("tcp/[::1]:7447"));
        for bad in [
            "udp/127.0.0.1:7447",
            "tcp/127.0.0.1",
            "tcp/:7447",
            "127.0.0.1:7447",
            "tcp/h:99999",
        ] {
            assert!(!is_tcp_endpoint(bad), "{bad}");
        }
        let section = ZenohSection {
            namespace: "run/*".into(),
            ..ZenohSection::default()
        };
        assert_eq!(section.validate().unwrap_err().0, "namespace");
        let section = ZenohSection {
            lease_ms: 5,
            ..ZenohSection::default()
        };
        assert_eq!(section.validate().unwrap_err().0, "lease_ms");
    }

    #[test]
    fn key_chunks_are_plain() {
        assert!(is_key_chunk("a1b2-c_3"));
        for bad in ["", "a/b", "a*", "x".repeat(65).as_str()] {
            assert!(!is_key_chunk(bad), "{bad}");
        }
    }
}
