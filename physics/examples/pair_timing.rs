use csm_physics::CoreShell;
use csm_physics::lubrication::*;
fn main() {
    let hs = CoreShell::new(1.0, f64::INFINITY).unwrap().coefficients(20).unwrap();
    let t = std::time::Instant::now();
    let table = csm_physics::two_body::ExactPairTable::new(&hs).unwrap();
    println!("table {:.1} s", t.elapsed().as_secs_f64());
    let c = table.at_order(&hs, 1).unwrap();
    for s in [2.05, 2.1, 2.2, 2.3, 2.4, 2.45, 2.49, 2.51, 2.6, 3.0, 3.5] {
        let corr = c.functions(s).unwrap().unwrap().to_array();
        let ex = resistance(&hs, s).unwrap().to_array();
        let l1 = multipole_resistance(&hs, s, 1).unwrap().to_array();
        let err: Vec<String> = (0..10).map(|k| format!("{:.1e}", (l1[k] + corr[k] - ex[k]).abs())).collect();
        println!("s {s}: {}", err.join(" "));
    }
}
