//! A crb.csv comes from another program: any text is refused with a message naming the file,
//! or read to exactly its values; never a panic.

use campaign::bound::Bound;
use proptest::prelude::*;

fn load(text: &str) -> Result<Bound, String> {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("crb.csv");
    std::fs::write(&p, text).unwrap();
    Bound::load(&p).map_err(|e| e.to_string())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,200}") {
        if let Err(e) = load(&text) {
            prop_assert!(e.contains("crb.csv"), "{e}");
        }
    }

    #[test]
    fn edited_bound_files_never_panic(pos in 0usize..60, byte in any::<u8>()) {
        let mut text = b"t,base.mass,link4.izz\n0,0,0\n1,2.5,0.125\n2,1.25,0.0625\n".to_vec();
        let i = pos % text.len();
        text[i] = byte;
        if let Ok(text) = String::from_utf8(text) {
            match load(&text) {
                Ok(b) => {
                    for t in &b.t {
                        for n in &b.names {
                            let _ = b.at(n, *t);
                        }
                    }
                }
                Err(e) => prop_assert!(e.contains("crb.csv"), "{e}"),
            }
        }
    }

    #[test]
    fn valid_tables_read_to_their_values(
        rows in proptest::collection::vec(proptest::collection::vec(0.0f64..1e6, 3), 1..20),
    ) {
        let mut text = String::from("t,a.mass,a.izz,b.mass\n");
        for (i, r) in rows.iter().enumerate() {
            text += &format!("{},{},{},{}\n", i, r[0], r[1], r[2]);
        }
        let b = load(&text).unwrap();
        for (i, r) in rows.iter().enumerate() {
            for (j, name) in ["a.mass", "a.izz", "b.mass"].iter().enumerate() {
                let want = (r[j] > 0.0).then_some(r[j]);
                prop_assert_eq!(b.at(name, i as f64).unwrap(), want);
            }
        }
        prop_assert!(b.at("c.mass", 0.0).is_err());
        // an empty field is "not estimated at this row", like 0
        let sparse = load(&text.replacen(&format!("0,{},", rows[0][0]), "0,,", 1)).unwrap();
        prop_assert_eq!(sparse.at("a.mass", 0.0).unwrap(), None);
        prop_assert!(b.at("a.mass", rows.len() as f64 + 0.5).is_err());
    }
}
