//! Shared by the benches: the bundled ESO 35-layer median profile read from data/ (benches
//! only; the core itself reads no files).

use skycov_core::Atmosphere;

/// ESO 35-layer median (r0 = 0.157 m at zenith) with outer scale `l0_m`.
pub fn eso_median(l0_m: f64) -> Atmosphere {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/eso_elt_35layer_cn2.csv");
    let text = std::fs::read_to_string(path).expect("data/eso_elt_35layer_cn2.csv");
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (ch, cw, cv, cd) = (
        col("altitude_m"),
        col("w_median_6dig"),
        col("wind_speed_median_mps"),
        col("wind_dir_morfeo_deg"),
    );
    let (mut h, mut w, mut v, mut d) = (vec![], vec![], vec![], vec![]);
    for line in lines {
        let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
        h.push(f[ch]);
        w.push(f[cw]);
        v.push(f[cv]);
        d.push(f[cd]);
    }
    Atmosphere::new(&h, &w, &v, &d, 0.157, l0_m, 0.0).unwrap()
}
