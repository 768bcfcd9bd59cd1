//! A network namespace of a test's own (`ip netns`, which needs root or passwordless sudo, as
//! CI has): its loopback and its ports belong to that test alone, so fixed ports cannot be
//! taken by anyone else, and the processes it starts there reach nothing outside.

use std::ffi::OsStr;
use std::process::Command;

pub struct Netns {
    name: String,
}

/// `ip` as root: directly, or through `sudo -n`.
fn ip() -> Command {
    if nix::unistd::getuid().is_root() {
        Command::new("ip")
    } else {
        let mut sudo = Command::new("sudo");
        sudo.args(["-n", "ip"]);
        sudo
    }
}

fn run(mut command: Command) {
    let out = command.output().expect("ip runs (Debian's iproute2)");
    assert!(
        out.status.success(),
        "{command:?}: {} (network namespaces need root or passwordless sudo, as CI has)",
        String::from_utf8_lossy(&out.stderr)
    );
}

impl Netns {
    /// A new namespace with its loopback up.
    pub fn new(label: &str) -> Netns {
        let name = format!("it2t-{}-{label}", std::process::id());
        let mut add = ip();
        add.args(["netns", "add", &name]);
        run(add);
        let netns = Netns { name };
        let mut up = ip();
        up.args(["-n", &netns.name, "link", "set", "lo", "up"]);
        run(up);
        netns
    }

    /// `program` to be run in the namespace; its pid is the program's own.
    pub fn command(&self, program: impl AsRef<OsStr>) -> Command {
        let mut command = ip();
        command.args(["netns", "exec", &self.name]).arg(program);
        command
    }

    /// The test binary's `it2track`, to be run in the namespace.
    pub fn it2track(&self) -> Command {
        self.command(env!("CARGO_BIN_EXE_it2track"))
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = ip().args(["netns", "del", &self.name]).output();
    }
}
