//! Which build this is: the crate version, the git commit the tree was built from (and whether
//! it differed from it), and the numerics fingerprint (see `build.rs` for what it hashes).
//! Workers send it with every lease request; the server compares it with its own and names it
//! in every result, so a recorded number can be traced to the code that made it.

use csm_shared::service::{BuildInfo, PROTOCOL_VERSION};

/// The git commit of this build (`unknown` when built without git and without
/// `CSM_BUILD_COMMIT`).
pub const COMMIT: &str = env!("CSM_BUILD_COMMIT");

/// True when the tracked files differed from [`COMMIT`] at build time.
pub const DIRTY: bool = matches!(env!("CSM_BUILD_DIRTY").as_bytes(), b"true");

/// The numerics fingerprint of this build.
pub const NUMERICS: &str = env!("CSM_NUMERICS");

/// This build.
pub fn this_build() -> BuildInfo {
    BuildInfo {
        version: csm_shared::CODE_VERSION.to_string(),
        commit: COMMIT.to_string(),
        dirty: DIRTY,
        numerics: NUMERICS.to_string(),
        protocol: PROTOCOL_VERSION,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_build_names_a_commit_and_a_fingerprint() {
        let b = this_build();
        eprintln!("this build: {}", b.describe());
        assert_eq!(b.numerics.len(), 16, "{b:?}");
        assert!(b.numerics.bytes().all(|c| c.is_ascii_hexdigit()));
        assert!(b.commit == "unknown" || b.commit.len() == 40, "{b:?}");
        assert!(b.incompatibility(&b).is_none());
    }

    #[test]
    fn another_fingerprint_or_protocol_is_refused_naming_both_builds() {
        let server = this_build();
        let worker = BuildInfo {
            numerics: "0000000000000000".to_string(),
            commit: "0123456789abcdef0123456789abcdef01234567".to_string(),
            ..server.clone()
        };
        let why = server.incompatibility(&worker).expect("refused");
        assert!(why.contains("numerics 0000000000000000"), "{why}");
        assert!(
            why.contains(&format!("numerics {}", server.numerics)),
            "{why}"
        );
        assert!(why.contains("0123456789ab"), "{why}");
        let older = BuildInfo {
            protocol: PROTOCOL_VERSION - 1,
            ..server.clone()
        };
        assert!(server.incompatibility(&older).unwrap().contains("protocol"));
        // A worker from another commit with the same numerics computes the same values.
        let docs_only = BuildInfo {
            commit: "feedfacefeedfacefeedfacefeedfacefeedface".to_string(),
            dirty: true,
            ..server.clone()
        };
        assert!(server.incompatibility(&docs_only).is_none());
    }
}
