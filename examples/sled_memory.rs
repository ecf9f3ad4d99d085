//! sled's own memory per write, apart from travd: rewrites a growing value
//! the way a mission's last block of samples grows (200 bytes a write, a
//! new key every 20 kB), on a 4 MiB cache, and prints resident memory.
//!
//! `cargo run --release --example sled_memory -- 450000` (writes; docs/operations.md
//! quotes what it printed).

fn resident_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("VmRSS:"))?.to_string();
            line.split_whitespace().nth(1)?.parse().ok()
        })
        .unwrap_or(0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let writes: u64 = std::env::args()
        .nth(1)
        .map(|n| n.parse())
        .transpose()?
        .unwrap_or(450_000);
    let dir = std::env::temp_dir().join(format!("travd-sled-memory-{}", std::process::id()));
    let db = sled::Config::new()
        .path(&dir)
        .cache_capacity(4 << 20)
        .open()?;
    let tree = db.open_tree("samples")?;
    let (mut key, mut value) = (0u64, Vec::new());
    for i in 0..writes {
        value.extend_from_slice(&[7u8; 200]);
        if value.len() > 20_000 {
            key += 1;
            value.truncate(200);
        }
        tree.insert(key.to_be_bytes(), value.as_slice())?;
        db.flush()?;
        if i % 50_000 == 0 {
            println!("{i:>8} writes: resident {} kB", resident_kb());
        }
    }
    println!("{writes:>8} writes: resident {} kB", resident_kb());
    drop(tree);
    drop(db);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
