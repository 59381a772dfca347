//! The disk cache of the exact two-body tables (`csm_compute::pair_cache`): a stored table reads
//! back bit for bit; a file cut short, bit-flipped, of another format or written for other
//! parameters is detected, never trusted, and rebuilt into a valid file.

use csm_compute::pair_cache::{
    self, CacheError, ModelKey, Origin, decode, encode, fetch, load, store,
};
use csm_physics::CoreShell;

fn coefficients(gamma: f64, y: f64) -> csm_physics::Coefficients {
    CoreShell::new(gamma, y).unwrap().coefficients(2).unwrap()
}

/// Builds (or reads) the table of (gamma, y) in `dir` and checks the file is valid afterwards.
fn fetched(dir: &std::path::Path, gamma: f64, y: f64) -> Origin {
    let c = coefficients(gamma, y);
    let key = ModelKey::of(&c);
    let (_, origin) = fetch(&c, &key, Some(dir)).unwrap();
    assert!(
        load(dir, &key).unwrap().is_some(),
        "a valid file is left behind"
    );
    origin
}

#[test]
fn stored_tables_read_back_exactly_and_hard_spheres_share_one_file() {
    let dir = tempfile::tempdir().unwrap();
    let c = coefficients(0.9, 20.0);
    let key = ModelKey::of(&c);
    assert_eq!(
        key.file_name(),
        format!(
            "pair-v{}-gamma0.9-y20.bin",
            csm_physics::two_body::TABLE_FORMAT
        )
    );
    assert_eq!(fetched(dir.path(), 0.9, 20.0), Origin::Built);
    assert_eq!(fetched(dir.path(), 0.9, 20.0), Origin::Disk);
    let built = csm_physics::two_body::ExactPairTable::new(&c).unwrap();
    let read = load(dir.path(), &key).unwrap().unwrap();
    assert_eq!(
        encode(&key, &read),
        encode(&key, &built),
        "bit-for-bit round trip"
    );
    assert_eq!(
        ModelKey::of(&coefficients(1.0, 7.0)),
        ModelKey::of(&coefficients(0.3, f64::INFINITY))
    );
}

#[test]
fn damaged_or_foreign_files_are_detected_and_rebuilt() {
    let dir = tempfile::tempdir().unwrap();
    let c = coefficients(0.6, 10.0);
    let key = ModelKey::of(&c);
    fetched(dir.path(), 0.6, 10.0);
    let path = dir.path().join(key.file_name());
    let good = std::fs::read(&path).unwrap();

    // Cut short (at several lengths, the header included).
    for len in [0, 5, 30, good.len() / 2, good.len() - 1] {
        std::fs::write(&path, &good[..len]).unwrap();
        let err = load(dir.path(), &key).unwrap_err();
        assert!(
            matches!(err, CacheError::Corrupt(_) | CacheError::Foreign(_)),
            "cut to {len}: {err}"
        );
        assert_eq!(
            fetched(dir.path(), 0.6, 10.0),
            Origin::Built,
            "cut to {len}: rebuilt"
        );
    }
    // One bit flipped, in the header, the values and the checksum.
    for at in [20, good.len() / 3, good.len() - 2] {
        let mut bad = good.clone();
        bad[at] ^= 0x10;
        std::fs::write(&path, &bad).unwrap();
        assert!(
            matches!(load(dir.path(), &key), Err(CacheError::Corrupt(_))),
            "bit flipped at {at}"
        );
        assert_eq!(fetched(dir.path(), 0.6, 10.0), Origin::Built);
    }
    // Another format version (checksum made right, so only the version can refuse it).
    let mut other = good[..good.len() - 4].to_vec();
    other[8..12].copy_from_slice(&(csm_physics::two_body::TABLE_FORMAT + 1).to_le_bytes());
    let crc = crc32(&other);
    other.extend_from_slice(&crc.to_le_bytes());
    std::fs::write(&path, &other).unwrap();
    assert!(matches!(
        load(dir.path(), &key),
        Err(CacheError::Foreign(_))
    ));
    assert_eq!(fetched(dir.path(), 0.6, 10.0), Origin::Built);
    // Written for other parameters, under this model's name.
    let other_c = coefficients(0.6, 11.0);
    let other_table = csm_physics::two_body::ExactPairTable::new(&other_c).unwrap();
    std::fs::write(&path, encode(&ModelKey::of(&other_c), &other_table)).unwrap();
    assert!(matches!(
        load(dir.path(), &key),
        Err(CacheError::Foreign(_))
    ));
    let listed = pair_cache::list(dir.path()).unwrap();
    assert!(
        listed.len() == 1 && listed[0].model.is_err(),
        "list flags the foreign file"
    );
    assert_eq!(fetched(dir.path(), 0.6, 10.0), Origin::Built);
    assert_eq!(
        std::fs::read(&path).unwrap(),
        good,
        "the rebuilt file is the original one"
    );
    // Not a table at all.
    std::fs::write(&path, b"hello").unwrap();
    assert!(decode(b"hello").is_err());
    assert_eq!(fetched(dir.path(), 0.6, 10.0), Origin::Built);
}

#[test]
fn store_leaves_no_temporary_files_and_clear_removes_only_tables() {
    let dir = tempfile::tempdir().unwrap();
    let c = coefficients(0.0, 50.0);
    let key = ModelKey::of(&c);
    let table = csm_physics::two_body::ExactPairTable::new(&c).unwrap();
    store(dir.path(), &key, &table).unwrap();
    store(dir.path(), &key, &table).unwrap();
    std::fs::write(dir.path().join("notes.txt"), "keep me").unwrap();
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names.len(),
        2,
        "one table and the unrelated file: {names:?}"
    );
    assert_eq!(pair_cache::clear(dir.path()).unwrap(), 1);
    assert!(dir.path().join("notes.txt").exists());
    assert!(
        pair_cache::list(&dir.path().join("missing"))
            .unwrap()
            .is_empty()
    );
}

/// CRC-32 (IEEE), bit by bit: an independent check of the checksum the cache writes.
fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in data {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[test]
fn the_checksum_is_standard_crc32() {
    let c = coefficients(0.9, 20.0);
    let key = ModelKey::of(&c);
    let bytes = encode(
        &key,
        &csm_physics::two_body::ExactPairTable::new(&c).unwrap(),
    );
    let (body, tail) = bytes.split_at(bytes.len() - 4);
    assert_eq!(u32::from_le_bytes(tail.try_into().unwrap()), crc32(body));
    assert_eq!(crc32(b"123456789"), 0xcbf4_3926);
}
