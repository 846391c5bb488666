//! The structure-aware input generator of `tests/fuzz_loaders.rs`: random scene files, OBJ and
//! MTL files and small textures, built from the real grammar and key set and then damaged.
//!
//! Every case is a pure function of `(seed, index)` ([`case`]), so a failing case is replayed
//! from its index alone. A case is mostly valid with a few defects: each key or statement is
//! written correctly with high probability and otherwise replaced by a wrong type, an extreme
//! number (NaN, ±inf, 1e39, i64 limits), a missing or odd file, or damaged text (truncated,
//! duplicated or deleted lines, invalid UTF-8, deep nesting). Fully random bytes would stop at
//! the TOML or OBJ tokenizer; these reach the checks behind it.
//!
//! File contents may hold `$DIR`, which the runner replaces by the case's folder (absolute
//! paths).
#![allow(dead_code)]

use std::fmt::Write as _;

/// One input: files (name relative to the case's folder, contents) and the file to load.
#[derive(Clone, Debug, Default)]
pub struct Case {
    /// The files to write.
    pub files: Vec<(String, Vec<u8>)>,
    /// The file handed to `scene::load` (`scene.toml` or an `.obj`).
    pub entry: String,
}

impl Case {
    /// The contents of `name`, if the case has that file.
    pub fn file(&self, name: &str) -> Option<&[u8]> {
        self.files
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, b)| b.as_slice())
    }

    fn set(&mut self, name: &str, bytes: Vec<u8>) {
        match self.files.iter_mut().find(|(n, _)| n == name) {
            Some(f) => f.1 = bytes,
            None => self.files.push((name.to_string(), bytes)),
        }
    }
}

/// SplitMix64: small, fast, and good enough to drive a generator.
#[derive(Clone, Debug)]
pub struct Rng(u64);

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// The stream of case `index` under `seed`.
    pub fn new(seed: u64, index: u64) -> Rng {
        Rng(splitmix(
            seed ^ splitmix(index.wrapping_mul(0xD1B5_4A32_D192_ED03)),
        ))
    }

    /// 64 random bits.
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    /// Uniform in `lo..=hi`.
    pub fn int(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.next() % (hi - lo + 1) as u64) as i64
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// One of `items`.
    pub fn pick<T: Copy>(&mut self, items: &[T]) -> T {
        items[self.below(items.len())]
    }
}

/// Numbers that break things: non-finite, out of `f32` range, subnormal, signed zero, integer
/// limits, and text that is almost a number.
const BAD_NUMBERS: &[&str] = &[
    "nan",
    "-nan",
    "inf",
    "-inf",
    "1e39",
    "-1e39",
    "3.4028235e38",
    "-3.4028235e38",
    "1e-45",
    "1e-300",
    "-0",
    "0",
    "1e400",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551616",
    "4294967296",
    "4000000000",
    "1e12",
    "-1",
    "1e-8",
    "1e8",
];

/// Text that a number parser must reject (or that TOML reads differently).
const NOT_NUMBERS: &[&str] = &[
    "0x10", "1,5", "", "١", "1e", ".", "+.5", "1_0", "NaN", "Infinity", "x",
];

fn plain_float(r: &mut Rng, lo: f64, hi: f64) -> String {
    let v = lo + (hi - lo) * r.unit();
    match r.below(3) {
        0 => format!("{}", v.round()),
        1 => format!("{v:.2}"),
        _ => format!("{v:.6}"),
    }
}

/// A number for a text format (OBJ, MTL): mostly in `lo..hi`, sometimes a bad one.
fn number(r: &mut Rng, lo: f64, hi: f64, bad: f64) -> String {
    if r.chance(bad) {
        if r.chance(0.8) {
            r.pick(BAD_NUMBERS).to_string()
        } else {
            r.pick(NOT_NUMBERS).to_string()
        }
    } else {
        plain_float(r, lo, hi)
    }
}

// ---------------------------------------------------------------------------------------------
// TOML values

/// A TOML float: mostly in `lo..hi`, sometimes extreme (TOML spells `nan` and `inf` itself).
fn toml_float(r: &mut Rng, lo: f64, hi: f64, bad: f64) -> String {
    if r.chance(bad) {
        match r.below(4) {
            0 => r
                .pick(&["nan", "+nan", "-nan", "inf", "+inf", "-inf"])
                .to_string(),
            1 => r
                .pick(&[
                    "1e39", "-1e39", "3.5e38", "1e-45", "1e-40", "-0.0", "1e308", "0.0",
                ])
                .to_string(),
            2 => r
                .pick(&[
                    "9223372036854775807",
                    "-9223372036854775808",
                    "4294967296",
                    "-1",
                    "0",
                ])
                .to_string(),
            _ => wrong_value(r, 0),
        }
    } else {
        let s = plain_float(r, lo, hi);
        if s.contains('.') || r.chance(0.5) {
            s
        } else {
            format!("{s}.0")
        }
    }
}

/// A TOML integer: mostly in `lo..=hi`, sometimes extreme.
fn toml_int(r: &mut Rng, lo: i64, hi: i64, bad: f64) -> String {
    if r.chance(bad) {
        match r.below(3) {
            0 => r
                .pick(&[
                    "0",
                    "-1",
                    "4294967295",
                    "4294967296",
                    "9223372036854775807",
                    "-9223372036854775808",
                    "1000000000000",
                    "16385",
                    "65536",
                    "0x7fffffff",
                    "1_000_000",
                ])
                .to_string(),
            1 => r.pick(&["1.5", "1e12", "nan", "inf"]).to_string(),
            _ => wrong_value(r, 0),
        }
    } else {
        r.int(lo, hi).to_string()
    }
}

fn toml_vec3(r: &mut Rng, lo: f64, hi: f64, bad: f64) -> String {
    if r.chance(bad * 0.5) {
        return match r.below(5) {
            0 => "[]".into(),
            1 => format!("[{}, {}]", plain_float(r, lo, hi), plain_float(r, lo, hi)),
            2 => format!(
                "[{}, {}, {}, {}]",
                plain_float(r, lo, hi),
                plain_float(r, lo, hi),
                plain_float(r, lo, hi),
                plain_float(r, lo, hi)
            ),
            3 => "[0, 0, 0]".into(),
            _ => wrong_value(r, 0),
        };
    }
    let c: Vec<String> = (0..3).map(|_| toml_float(r, lo, hi, bad * 0.5)).collect();
    format!("[{}]", c.join(", "))
}

fn toml_rgb(r: &mut Rng, lo: f64, hi: f64, bad: f64) -> String {
    if r.chance(0.4) {
        toml_float(r, lo, hi, bad)
    } else {
        toml_vec3(r, lo, hi, bad)
    }
}

/// A TOML string literal of `s`, escaped.
pub fn toml_str(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 || c == '\u{7f}' => {
                let _ = write!(out, "\\u{:04X}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Strings that are odd as names or paths.
const ODD_STRINGS: &[&str] = &[
    "",
    " ",
    "é",
    "名前",
    "\u{202e}rtl",
    "a\u{0}b",
    "😀",
    "\u{FEFF}bom",
    "line\nbreak",
    "tab\there",
    "..",
    "/",
    "$DIR",
];

fn toml_choice(r: &mut Rng, good: &[&str], bad: f64) -> String {
    if r.chance(bad) {
        if r.chance(0.7) {
            toml_str(r.pick(ODD_STRINGS))
        } else {
            wrong_value(r, 0)
        }
    } else {
        toml_str(r.pick(good))
    }
}

fn toml_bool(r: &mut Rng, bad: f64) -> String {
    if r.chance(bad) {
        wrong_value(r, 0)
    } else {
        r.pick(&["true", "false"]).to_string()
    }
}

/// A value of some random type (for a key that expects another), nesting at most a few levels.
fn wrong_value(r: &mut Rng, depth: usize) -> String {
    let n = if depth > 2 { 6 } else { 8 };
    if depth == 0 && r.chance(0.03) {
        return deep_array(r);
    }
    match r.below(n) {
        0 => toml_str(r.pick(&["x", "1", "true", "[1, 2, 3]", "nan"])),
        1 => r.pick(&["true", "false"]).to_string(),
        2 => r.int(-5, 5).to_string(),
        3 => r.pick(&["1.5", "-2.5", "nan", "inf"]).to_string(),
        4 => r
            .pick(&[
                "1979-05-27T07:32:00Z",
                "1979-05-27",
                "07:32:00",
                "1979-05-27T00:32:00.999999-07:00",
            ])
            .to_string(),
        5 => "[]".into(),
        6 => {
            let k = r.below(4);
            let items: Vec<String> = (0..k).map(|_| wrong_value(r, depth + 1)).collect();
            format!("[{}]", items.join(", "))
        }
        _ => {
            let k = r.below(3);
            let items: Vec<String> = (0..k)
                .map(|i| format!("k{i} = {}", wrong_value(r, depth + 1)))
                .collect();
            format!("{{ {} }}", items.join(", "))
        }
    }
}

/// `[[[[...1...]]]]`, from a few levels to far deeper than any schema.
fn deep_array(r: &mut Rng) -> String {
    let depth = r.pick(&[3usize, 20, 200, 2_000, 20_000]);
    let mut s = "[".repeat(depth);
    s.push('1');
    s.push_str(&"]".repeat(depth));
    s
}

// ---------------------------------------------------------------------------------------------
// Scene files

/// Paths for `[[model]].path`: the case's OBJ mostly, else files that are missing, not OBJ, or
/// special.
fn model_path(r: &mut Rng, obj_names: &[&str], bad: f64) -> String {
    if r.chance(bad) {
        toml_str(r.pick(&[
            "missing.obj",
            "model.OBJ",
            "scene.toml",
            "model.mtl",
            "tex.png",
            "",
            ".obj",
            "sub/../model.obj",
            "$DIR/model.obj",
            "/dev/null.obj",
            "nodir/model.obj",
            "model.obj\u{0}x",
            "modèle.obj",
            "model.obj/",
        ]))
    } else {
        toml_str(r.pick(obj_names))
    }
}

fn transform_op(r: &mut Rng, bad: f64) -> String {
    match r.below(7) {
        0 => format!("{{ translate = {} }}", toml_vec3(r, -10.0, 10.0, bad)),
        1 => format!("{{ rotate_x = {} }}", toml_float(r, -360.0, 360.0, bad)),
        2 => format!("{{ rotate_y = {} }}", toml_float(r, -360.0, 360.0, bad)),
        3 => format!("{{ rotate_z = {} }}", toml_float(r, -360.0, 360.0, bad)),
        4 => format!(
            "{{ rotate = {{ axis = {}, degrees = {} }} }}",
            toml_vec3(r, -1.0, 1.0, bad),
            toml_float(r, -180.0, 180.0, bad)
        ),
        5 => {
            if r.chance(0.5) {
                format!("{{ scale = {} }}", toml_float(r, 0.1, 10.0, bad))
            } else {
                format!("{{ scale = {} }}", toml_vec3(r, -3.0, 3.0, bad))
            }
        }
        _ => {
            let mut rows = Vec::new();
            for i in 0..4 {
                let row: Vec<String> = (0..4)
                    .map(|j| {
                        if i == 3 && !r.chance(bad) {
                            if j == 3 { "1" } else { "0" }.to_string()
                        } else if i == j && r.chance(0.7) {
                            toml_float(r, 0.5, 2.0, bad * 0.3)
                        } else {
                            toml_float(r, -1.0, 1.0, bad * 0.3)
                        }
                    })
                    .collect();
                rows.push(format!("[{}]", row.join(", ")));
            }
            format!("{{ matrix = [{}] }}", rows.join(", "))
        }
    }
}

/// The `[[model]]` tables.
fn model_tables(r: &mut Rng, obj_names: &[&str], bad: f64, out: &mut String) {
    let n = match r.below(10) {
        _ if r.chance(bad) => 0,
        0..=7 => 1,
        _ => 2,
    };
    for _ in 0..n {
        out.push_str("[[model]]\n");
        let generated = r.chance(0.06);
        if generated {
            let name = toml_choice(r, &["city", "courtyard", "spheres"], bad);
            let _ = writeln!(out, "generator = {name}");
            // Small counts only: a city of 2e8 triangles is allowed, and slow by design.
            if r.chance(0.4) {
                let _ = writeln!(out, "triangles = {}", toml_int(r, 10_000, 20_000, bad));
            }
            if r.chance(0.4) {
                let _ = writeln!(out, "seed = {}", toml_int(r, 0, 5, bad));
            }
            if r.chance(0.3) {
                let _ = writeln!(out, "arches = {}", toml_int(r, 1, 3, bad));
            }
            if r.chance(bad) {
                let _ = writeln!(out, "path = {}", model_path(r, obj_names, 0.0));
            }
        } else {
            if !r.chance(bad * 0.3) {
                let _ = writeln!(out, "path = {}", model_path(r, obj_names, bad));
            }
            if r.chance(bad * 0.3) {
                let _ = writeln!(out, "seed = {}", toml_int(r, 0, 5, 0.0));
            }
        }
        if r.chance(0.3) {
            let _ = writeln!(out, "face_normals = {}", toml_bool(r, bad));
        }
        if r.chance(0.5) {
            let k = r.below(4);
            let ops: Vec<String> = (0..k).map(|_| transform_op(r, bad)).collect();
            if r.chance(bad * 0.3) {
                let _ = writeln!(out, "transform = {}", wrong_value(r, 0));
            } else {
                let _ = writeln!(out, "transform = [{}]", ops.join(", "));
            }
        }
        if r.chance(bad * 0.2) {
            let _ = writeln!(out, "colour = {}", wrong_value(r, 0));
        }
    }
}

fn camera_table(r: &mut Rng, bad: f64, out: &mut String) {
    out.push_str("[camera]\n");
    let thin = r.chance(0.2);
    if thin || r.chance(0.2) {
        let model = toml_choice(r, &["pinhole", "thin_lens", "orthographic"], bad);
        let model = if thin && !r.chance(bad) {
            toml_str("thin_lens")
        } else {
            model
        };
        let _ = writeln!(out, "model = {model}");
    }
    if !r.chance(bad * 0.3) {
        let _ = writeln!(out, "position = {}", toml_vec3(r, -5.0, 5.0, bad));
    }
    if !r.chance(bad * 0.3) {
        let _ = writeln!(out, "look_at = {}", toml_vec3(r, -1.0, 1.0, bad));
    }
    if r.chance(0.4) {
        let up = if r.chance(0.7) {
            "[0, 1, 0]".to_string()
        } else {
            toml_vec3(r, -1.0, 1.0, bad)
        };
        let _ = writeln!(out, "up = {up}");
    }
    if r.chance(0.5) {
        let _ = writeln!(out, "fov_y = {}", toml_float(r, 1.0, 179.0, bad));
    }
    if thin || r.chance(bad * 0.3) {
        if !r.chance(bad * 0.3) {
            let _ = writeln!(out, "lens_radius = {}", toml_float(r, 0.0, 0.5, bad));
        }
        if !r.chance(bad * 0.3) {
            let _ = writeln!(out, "focus_distance = {}", toml_float(r, 0.1, 10.0, bad));
        }
    }
}

fn image_table(r: &mut Rng, bad: f64, out: &mut String) {
    out.push_str("[image]\n");
    if r.chance(0.8) {
        let _ = writeln!(out, "width = {}", toml_int(r, 1, 64, bad));
    }
    if r.chance(0.8) {
        let _ = writeln!(out, "height = {}", toml_int(r, 1, 64, bad));
    }
}

fn render_table(r: &mut Rng, bad: f64, out: &mut String) {
    out.push_str("[render]\n");
    type Value = fn(&mut Rng, f64) -> String;
    let keys: &[(&str, Value)] = &[
        ("spp", |r, b| toml_int(r, 1, 16, b)),
        ("integrator", |r, b| {
            toml_choice(
                r,
                &["pt", "path", "lt", "twoway", "bdpt", "cbdpt", "auto"],
                b,
            )
        }),
        ("max_depth", |r, b| toml_int(r, 1, 8, b)),
        ("rr_depth", |r, b| {
            if r.chance(0.3) {
                toml_choice(r, &["off"], b)
            } else {
                toml_int(r, 1, 8, b)
            }
        }),
        ("seed", |r, b| toml_int(r, 0, 1000, b)),
        ("connections", |r, b| toml_int(r, 1, 4, b)),
        ("pool", |r, b| toml_int(r, 0, 64, b)),
    ];
    for (key, value) in keys {
        if r.chance(0.4) {
            let _ = writeln!(out, "{key} = {}", value(r, bad));
        }
    }
}

fn environment_table(r: &mut Rng, bad: f64, array: bool, out: &mut String) {
    out.push_str(if array {
        "[[environment]]\n"
    } else {
        "[environment]\n"
    });
    let kind = r.pick(&["uniform", "map", "sky"]);
    let kind_given = kind != "uniform" || r.chance(0.5);
    if kind_given {
        let t = if r.chance(bad * 0.5) {
            toml_choice(r, &["Uniform", "hdr", "sun"], 0.3)
        } else {
            toml_str(kind)
        };
        let _ = writeln!(out, "type = {t}");
    }
    let mut key = |r: &mut Rng, name: &str, needed: bool, value: &dyn Fn(&mut Rng) -> String| {
        let give = if needed {
            !r.chance(bad * 0.3)
        } else {
            r.chance(bad * 0.15)
        };
        if give {
            let _ = writeln!(out, "{name} = {}", value(r));
        }
    };
    let uniform = kind == "uniform";
    let map = kind == "map";
    let sky = kind == "sky";
    key(r, "radiance", uniform, &|r| toml_rgb(r, 0.0, 2.0, bad));
    key(r, "path", map, &|r| {
        if r.chance(bad) {
            toml_str(r.pick(&[
                "missing.exr",
                "model.obj",
                "",
                "/dev/zero",
                "/dev/null",
                "/proc/self/status",
                "$DIR",
                "tex.jpg",
            ]))
        } else {
            toml_str(r.pick(&["tex.exr", "tex.png", "tex.jpg"]))
        }
    });
    let map_opt = |r: &mut Rng| map && r.chance(0.5);
    let (i, u, rot) = (map_opt(r) || sky, map_opt(r), map_opt(r));
    if i || r.chance(bad * 0.15) {
        let _ = writeln!(out, "intensity = {}", toml_float(r, 0.0, 4.0, bad));
    }
    if u || r.chance(bad * 0.15) {
        let _ = writeln!(out, "up = {}", toml_vec3(r, -1.0, 1.0, bad));
    }
    if rot || r.chance(bad * 0.15) {
        let _ = writeln!(out, "rotation = {}", toml_float(r, -360.0, 360.0, bad));
    }
    if sky || r.chance(bad * 0.1) {
        let by_date = r.chance(0.3);
        let mut maybe = |r: &mut Rng, name: &str, p: f64, value: String| {
            if r.chance(p) {
                let _ = writeln!(out, "{name} = {value}");
            }
        };
        let v = toml_float(r, 1.5, 10.0, bad);
        maybe(r, "turbidity", 0.5, v);
        if by_date {
            let date = if r.chance(bad) {
                toml_choice(
                    r,
                    &[
                        "2024-02-30",
                        "0000-01-01",
                        "9999-12-31",
                        "2024-13-01",
                        "24-1-1",
                    ],
                    0.3,
                )
            } else {
                toml_str(&format!(
                    "{:04}-{:02}-{:02}",
                    r.int(1900, 2100),
                    r.int(1, 12),
                    r.int(1, 28)
                ))
            };
            maybe(r, "date", 1.0 - bad * 0.3, date);
            let time = if r.chance(bad) {
                toml_choice(
                    r,
                    &["25:00", "12:60", "12", "-1:00", "12:00:61", "99999999:00"],
                    0.3,
                )
            } else {
                toml_str(&format!("{:02}:{:02}", r.int(0, 23), r.int(0, 59)))
            };
            maybe(r, "time", 1.0 - bad * 0.3, time);
            let v = toml_float(r, -90.0, 90.0, bad);
            maybe(r, "latitude", 1.0 - bad * 0.3, v);
            let v = toml_float(r, -180.0, 180.0, bad);
            maybe(r, "longitude", 0.5, v);
            let v = toml_float(r, -12.0, 14.0, bad);
            maybe(r, "timezone", 0.5, v);
            let v = toml_float(r, -360.0, 360.0, bad);
            maybe(r, "north", 0.3, v);
        } else {
            let v = toml_float(r, -10.0, 90.0, bad);
            maybe(r, "sun_elevation", 1.0 - bad * 0.3, v);
            let v = toml_float(r, -360.0, 360.0, bad);
            maybe(r, "sun_azimuth", 0.5, v);
        }
        let v = toml_bool(r, bad);
        maybe(r, "sun", 0.3, v);
        let v = toml_float(r, 0.1, 5.0, bad);
        maybe(r, "sun_diameter", 0.3, v);
        let v = toml_choice(r, &["contribution", "power"], bad);
        maybe(r, "sampling", 0.3, v);
        if r.chance(0.3) {
            let _ = writeln!(out, "up = {}", toml_vec3(r, -1.0, 1.0, bad));
        }
    }
}

/// A parallelogram portal's corners (sometimes not one).
fn portal_corners(r: &mut Rng, bad: f64) -> String {
    let c = ["[0, 1, 0]", "[1, 1, 0]", "[1, 1, 1]", "[0, 1, 1]"];
    if r.chance(bad) {
        match r.below(4) {
            0 => "[[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]]".into(),
            1 => "[[0, 1, 0], [1, 1, 0], [1, 1, 1]]".into(),
            2 => format!(
                "[{}, {}, {}, {}]",
                toml_vec3(r, -1.0, 1.0, bad),
                toml_vec3(r, -1.0, 1.0, bad),
                toml_vec3(r, -1.0, 1.0, bad),
                toml_vec3(r, -1.0, 1.0, bad)
            ),
            _ => "[[0, 1, 0], [1, 1, 0], [1, 1, nan], [0, 1, 1]]".into(),
        }
    } else if r.chance(0.5) {
        format!("[{}, {}, {}, {}]", c[0], c[1], c[2], c[3])
    } else {
        format!("[{}, {}, {}, {}]", c[0], c[3], c[2], c[1])
    }
}

fn portal_tables(r: &mut Rng, bad: f64, groups: &[&str], out: &mut String) {
    let n = if r.chance(0.2) { r.int(1, 2) } else { 0 };
    for _ in 0..n {
        out.push_str("[[portal]]\n");
        let by_group = r.chance(0.5);
        if by_group || r.chance(bad * 0.2) {
            let name = toml_choice(r, groups, bad);
            let _ = writeln!(out, "group = {name}");
        }
        if !by_group || r.chance(bad * 0.2) {
            let _ = writeln!(out, "corners = {}", portal_corners(r, bad));
        }
    }
}

fn material_tables(r: &mut Rng, bad: f64, names: &[&str], out: &mut String) {
    let n = if r.chance(0.3) { r.int(1, 3) } else { 0 };
    let mut used = Vec::new();
    for _ in 0..n {
        let name = if r.chance(bad * 0.5) {
            r.pick(&["nosuch", "\"quoted name\"", "\"\"", "'名前'", "a.b"])
        } else {
            r.pick(names)
        };
        // Each name once, unless the damage is a duplicate table.
        if used.contains(&name) && !r.chance(bad * 0.3) {
            continue;
        }
        used.push(name);
        // Bare keys as they are; quoted or dotted ones as written; the rest quoted.
        let bare = name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        let name = if bare || name.starts_with(['"', '\'']) || name.contains('.') {
            name.to_string()
        } else {
            toml_str(name)
        };
        let _ = writeln!(out, "[materials.{name}]");
        let kinds = [
            "lambertian",
            "mirror",
            "glass",
            "glossy",
            "conductor",
            "rough_glass",
        ];
        if r.chance(0.7) {
            let _ = writeln!(out, "kind = {}", toml_choice(r, &kinds, bad));
        }
        for key in ["albedo", "reflectance", "specular"] {
            if r.chance(0.25) {
                let _ = writeln!(out, "{key} = {}", toml_rgb(r, 0.0, 1.0, bad));
            }
        }
        if r.chance(0.25) {
            let _ = writeln!(out, "emission = {}", toml_rgb(r, 0.0, 10.0, bad));
        }
        if r.chance(0.2) {
            let _ = writeln!(out, "exponent = {}", toml_float(r, 1.0, 1000.0, bad));
        }
        if r.chance(0.2) {
            let _ = writeln!(out, "ior = {}", toml_float(r, 1.0, 2.5, bad));
        }
        if r.chance(0.2) {
            let _ = writeln!(out, "roughness = {}", toml_float(r, 0.001, 1.0, bad));
        }
    }
}

/// A whole scene file; `obj_names` are the OBJ files of the case, `materials` and `groups` the
/// names its OBJ and MTL files define.
fn scene_file(r: &mut Rng, obj_names: &[&str], materials: &[&str], groups: &[&str]) -> String {
    let bad = r.pick(&[0.0, 0.02, 0.05, 0.1, 0.3]);
    let mut out = String::new();
    if r.chance(0.1) {
        out.push_str("# a fuzzed scene\n");
    }
    let mut sections: Vec<String> = Vec::new();
    let mut s = String::new();
    model_tables(r, obj_names, bad, &mut s);
    sections.push(std::mem::take(&mut s));
    if r.chance(0.6) {
        camera_table(r, bad, &mut s);
        sections.push(std::mem::take(&mut s));
    }
    if r.chance(0.6) {
        image_table(r, bad, &mut s);
        sections.push(std::mem::take(&mut s));
    }
    if r.chance(0.6) {
        render_table(r, bad, &mut s);
        sections.push(std::mem::take(&mut s));
    }
    match r.below(6) {
        0 | 1 => {}
        2 | 3 => {
            environment_table(r, bad, false, &mut s);
            sections.push(std::mem::take(&mut s));
        }
        _ => {
            for _ in 0..r.int(1, 3) {
                environment_table(r, bad, true, &mut s);
            }
            sections.push(std::mem::take(&mut s));
        }
    }
    portal_tables(r, bad, groups, &mut s);
    sections.push(std::mem::take(&mut s));
    material_tables(r, bad, materials, &mut s);
    sections.push(std::mem::take(&mut s));
    // Structural damage: tables in another order, twice, unknown, or of the wrong kind.
    if r.chance(bad) {
        let i = r.below(sections.len());
        let j = r.below(sections.len());
        sections.swap(i, j);
    }
    if r.chance(bad) {
        let i = r.below(sections.len());
        let dup = sections[i].clone();
        sections.push(dup);
    }
    if r.chance(bad * 0.5) {
        sections.push(
            r.pick(&[
                "[unknown]\nx = 1\n",
                "[[camera]]\nposition = [0, 0, 1]\nlook_at = [0, 0, 0]\n",
                "[image.extra]\nx = 1\n",
                "model = \"model.obj\"\n",
                "[render]\n",
                "environment = 3\n",
                "environment = [1, 2]\n",
                "portal = {}\n",
                "[materials]\nred = 1\n",
                "materials = [1]\n",
                "camera.position = [0, 0, 1]\n",
            ])
            .to_string(),
        );
    }
    for sec in sections {
        out.push_str(&sec);
    }
    out
}

// ---------------------------------------------------------------------------------------------
// OBJ and MTL files

/// Group and object names a case may use (`Window` is the portal group).
const GROUP_NAMES: &[&str] = &[
    "Window",
    "floor",
    "box",
    "名前",
    "unnamed_object",
    "a b",
    "Window2",
];
/// Material names the MTL and `usemtl` draw from.
const MATERIAL_NAMES: &[&str] = &[
    "white",
    "light",
    "red",
    "glass",
    "default",
    "é",
    "two words",
];

fn face_index(r: &mut Rng, n: usize, bad: f64) -> String {
    if n == 0 && !r.chance(bad) {
        return "1".into();
    }
    if n == 0 || r.chance(bad) {
        if r.chance(0.6) {
            // Numbers out of range, which parse.
            return r
                .pick(&[
                    "0",
                    "-0",
                    "4000000000",
                    "4294967296",
                    "-4000000000",
                    "9223372036854775807",
                ])
                .to_string();
        }
        return r
            .pick(&[
                "0",
                "-0",
                "4000000000",
                "4294967296",
                "9223372036854775807",
                "-9223372036854775808",
                "99999999999999999999",
                "-4000000000",
                "1.5",
                "a",
                "+1",
                "1e3",
            ])
            .to_string();
    }
    if r.chance(0.15) {
        format!("-{}", r.int(1, n as i64))
    } else {
        r.int(1, n as i64).to_string()
    }
}

/// One OBJ file: vertices, optional texture coordinates and normals, faces in groups with
/// materials, and a portal quad `Window`, with defects at the rate `bad`.
fn obj_file(r: &mut Rng, mtl: Option<&str>, bad: f64) -> String {
    let mut lines: Vec<String> = Vec::new();
    let eol = if r.chance(0.1) { "\r\n" } else { "\n" };
    if r.chance(0.3) {
        lines.push("# fuzzed OBJ".into());
    }
    if let Some(m) = mtl {
        if !r.chance(bad * 0.3) {
            let name = if r.chance(bad * 0.3) {
                r.pick(&[
                    "missing.mtl",
                    "",
                    "model.obj",
                    "/dev/null",
                    "sub/model.mtl",
                    "model.mtl model.mtl",
                ])
                .to_string()
            } else {
                m.to_string()
            };
            let sep = if r.chance(bad * 0.3) { "\t" } else { " " };
            lines.push(format!("mtllib{sep}{name}"));
        }
    }
    // Vertices: a jittered grid of quads, plus the portal's parallelogram.
    let nv = r.int(3, 10) as usize;
    for _ in 0..nv {
        let mut c: Vec<String> = (0..3).map(|_| number(r, -1.0, 1.0, bad * 0.1)).collect();
        if r.chance(bad * 0.1) {
            match r.below(4) {
                0 => c.truncate(r.below(3)),
                1 => c.push(number(r, -1.0, 2.0, 0.3)),
                2 => c.extend((0..3).map(|_| plain_float(r, 0.0, 1.0))),
                _ => c.extend((0..2).map(|_| plain_float(r, 0.0, 1.0))),
            }
        }
        lines.push(format!("v {}", c.join(" ")));
    }
    let portal = r.chance(0.3);
    let base = nv;
    if portal {
        for p in ["0 1 0", "1 1 0", "1 1 1", "0 1 1"] {
            lines.push(format!("v {p}"));
        }
    }
    let nvt = if r.chance(0.4) {
        r.int(1, 4) as usize
    } else {
        0
    };
    for _ in 0..nvt {
        let mut c: Vec<String> = (0..2).map(|_| number(r, 0.0, 1.0, bad * 0.3)).collect();
        if r.chance(0.2) {
            c.push("0".into());
        }
        lines.push(format!("vt {}", c.join(" ")));
    }
    let nvn = if r.chance(0.4) {
        r.int(1, 4) as usize
    } else {
        0
    };
    for _ in 0..nvn {
        let c: Vec<String> = (0..3).map(|_| number(r, -1.0, 1.0, bad * 0.3)).collect();
        lines.push(format!("vn {}", c.join(" ")));
    }
    let nf = r.int(1, 8);
    for _ in 0..nf {
        if r.chance(0.2) {
            let kw = if r.chance(0.5) { "g" } else { "o" };
            lines.push(format!("{kw} {}", r.pick(GROUP_NAMES)));
        }
        if r.chance(0.25) {
            lines.push(format!("usemtl {}", r.pick(MATERIAL_NAMES)));
        }
        let k = if r.chance(bad) {
            r.pick(&[0usize, 1, 2, 5, 6, 12])
        } else {
            r.pick(&[3usize, 3, 3, 4])
        };
        let form = r.below(4);
        let mut verts = Vec::new();
        for _ in 0..k {
            let v = face_index(r, nv, bad * 0.15);
            let vt = face_index(r, nvt, bad * 0.15);
            let vn = face_index(r, nvn, bad * 0.15);
            let w = match form {
                0 => v,
                1 if nvt > 0 || r.chance(bad) => format!("{v}/{vt}"),
                2 if nvn > 0 || r.chance(bad) => format!("{v}//{vn}"),
                3 if (nvt > 0 && nvn > 0) || r.chance(bad) => format!("{v}/{vt}/{vn}"),
                _ => v,
            };
            let w = if r.chance(bad * 0.1) {
                r.pick(&["1/2/3/4", "/", "//", "1//", "/1", "1/"])
                    .to_string()
            } else {
                w
            };
            verts.push(w);
        }
        let kw = if r.chance(bad * 0.2) {
            r.pick(&["l", "p", "F", "fo"])
        } else {
            "f"
        };
        lines.push(format!("{kw} {}", verts.join(" ")).trim_end().to_string());
    }
    if portal {
        let b = base + 1;
        let name = if r.chance(bad) {
            r.pick(GROUP_NAMES)
        } else {
            "Window"
        };
        lines.push(format!("g {name}"));
        // Wound so that its normal points down (-y), or the other way.
        if r.chance(0.5) {
            lines.push(format!("f {} {} {} {}", b, b + 1, b + 2, b + 3));
        } else {
            lines.push(format!("f {} {} {} {}", b, b + 3, b + 2, b + 1));
        }
    }
    // Statements a loader must skip, and (at the rate `bad`) ones it must reject.
    for _ in 0..r.below(3) {
        let line = if r.chance(bad) {
            r.pick(&[
                "v",
                "f",
                "vt nan nan",
                "vn",
                "usemtl",
                "mtllib",
                "\u{0}",
                "v 1 2",
                "vt",
                "f 1",
            ])
        } else if r.chance(0.15) {
            r.pick(&[
                "s 1",
                "s off",
                "l 1 2",
                "p 1",
                "cstype bspline",
                "vp 0.5",
                "g",
                "o",
                "#",
                "",
                "   ",
                "  g  indented",
                "\u{3000}g wide",
                "é ü ñ",
                "vn 0 0 0",
                "# f 1 2 3",
            ])
        } else {
            continue;
        };
        let at = r.below(lines.len() + 1);
        lines.insert(at, line.to_string());
    }
    // Faces before the vertices they name (relative indices then point nowhere).
    if r.chance(bad * 0.3) && lines.len() > 1 {
        let i = r.below(lines.len());
        let l = lines.remove(i);
        lines.insert(0, l);
    }
    let mut text = lines.join(eol);
    if !r.chance(bad * 0.2) {
        text.push_str(eol);
    }
    text
}

fn mtl_colour(r: &mut Rng, lo: f64, hi: f64, bad: f64) -> String {
    if r.chance(bad) {
        match r.below(4) {
            0 => String::new(),
            1 => format!("{} {}", plain_float(r, lo, hi), plain_float(r, lo, hi)),
            2 => "spectral file.spd".into(),
            _ => format!(
                "{} {} {} {}",
                number(r, lo, hi, 0.5),
                number(r, lo, hi, 0.5),
                number(r, lo, hi, 0.5),
                number(r, lo, hi, 0.5)
            ),
        }
    } else if r.chance(0.2) {
        number(r, lo, hi, bad)
    } else {
        (0..3)
            .map(|_| number(r, lo, hi, bad * 0.5))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// One MTL file defining some of `MATERIAL_NAMES`, naming the case's textures.
fn mtl_file(r: &mut Rng, bad: f64) -> String {
    let mut out = String::new();
    if r.chance(bad * 0.3) {
        out.push_str("Kd 1 0 0\n");
    }
    for _ in 0..r.int(1, 4) {
        let name = if r.chance(bad * 0.2) {
            ""
        } else {
            r.pick(MATERIAL_NAMES)
        };
        let _ = writeln!(out, "newmtl {name}");
        if !r.chance(0.2) {
            let _ = writeln!(out, "Kd {}", mtl_colour(r, 0.0, 1.0, bad));
        }
        if r.chance(0.3) {
            let _ = writeln!(out, "Ks {}", mtl_colour(r, 0.0, 1.0, bad));
        }
        if r.chance(0.25) {
            let _ = writeln!(out, "Ke {}", mtl_colour(r, 0.0, 20.0, bad));
        }
        if r.chance(0.1) {
            let _ = writeln!(out, "Ka {}", mtl_colour(r, 0.0, 1.0, bad));
        }
        if r.chance(0.1) {
            let _ = writeln!(out, "Tf {}", mtl_colour(r, 0.0, 1.0, bad));
        }
        if r.chance(0.2) {
            let _ = writeln!(out, "Ns {}", number(r, 0.0, 1000.0, bad));
        }
        if r.chance(0.2) {
            let _ = writeln!(out, "Ni {}", number(r, 1.0, 2.5, bad));
        }
        if r.chance(0.15) {
            let _ = writeln!(out, "d {}", number(r, 0.0, 1.0, bad));
        }
        if r.chance(0.4) {
            let illum = if r.chance(bad) {
                r.pick(&["-1", "11", "255", "256", "4294967296", "1.5", "x", ""])
                    .to_string()
            } else {
                r.int(0, 10).to_string()
            };
            let _ = writeln!(out, "illum {illum}");
        }
        if r.chance(0.3) {
            let tex = if r.chance(bad) {
                r.pick(&[
                    "missing.png",
                    "",
                    "/dev/zero",
                    "model.obj",
                    "$DIR/tex.png",
                    "-o 1 1 tex.png",
                ])
            } else {
                r.pick(&["tex.png", "tex.jpg", "tex.exr"])
            };
            let _ = writeln!(out, "map_Kd {tex}");
        }
        if r.chance(0.1) {
            let key = r.pick(&["map_Bump", "bump", "map_Ks", "map_d", "map_Ns", "map_Ka"]);
            let _ = writeln!(out, "{key} {}", r.pick(&["tex.png", ""]));
        }
        if r.chance(0.05) {
            let _ = writeln!(
                out,
                "{}",
                r.pick(&["Pr 0.5", "Tr 0.1", "sharpness 60", "é", "#"])
            );
        }
        if r.chance(bad) {
            let _ = writeln!(
                out,
                "{}",
                r.pick(&["Kd", "newmtl", "illum", "Ns", "d x", "map_Kd"])
            );
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Textures

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// A small PNG of some colour type and depth.
fn png_bytes(r: &mut Rng) -> Vec<u8> {
    let (w, h) = (r.int(1, 4) as u32, r.int(1, 4) as u32);
    let (color, depth, channels) = r.pick(&[
        (png::ColorType::Rgb, png::BitDepth::Eight, 3usize),
        (png::ColorType::Rgba, png::BitDepth::Eight, 4),
        (png::ColorType::Grayscale, png::BitDepth::Eight, 1),
        (png::ColorType::GrayscaleAlpha, png::BitDepth::Eight, 2),
        (png::ColorType::Rgb, png::BitDepth::Sixteen, 6),
        (png::ColorType::Grayscale, png::BitDepth::Sixteen, 2),
    ]);
    let data: Vec<u8> = (0..(w * h) as usize * channels)
        .map(|_| r.next() as u8)
        .collect();
    let mut out = Vec::new();
    {
        let mut e = png::Encoder::new(&mut out, w, h);
        e.set_color(color);
        e.set_depth(depth);
        let mut writer = e.write_header().expect("PNG header");
        writer.write_image_data(&data).expect("PNG data");
    }
    // Damage: claim huge dimensions (with a valid CRC, so the decoder believes them).
    if r.chance(0.15) {
        let (dw, dh) = r.pick(&[
            (1u32 << 31, 1u32 << 31),
            (100_000, 100_000),
            (0, 1),
            (65_535, 65_535),
            (1 << 24, 1),
        ]);
        out[16..20].copy_from_slice(&dw.to_be_bytes());
        out[20..24].copy_from_slice(&dh.to_be_bytes());
        let crc = crc32(&out[12..29]);
        out[29..33].copy_from_slice(&crc.to_be_bytes());
    }
    out
}

/// A small OpenEXR image (RGB, 32-bit float), with some non-finite or negative texels.
fn exr_bytes(r: &mut Rng) -> Vec<u8> {
    use exr::prelude::*;
    let (w, h) = (r.int(1, 4) as usize, r.int(1, 3) as usize);
    let bad = r.chance(0.2);
    let vals: Vec<f32> = (0..w * h * 3)
        .map(|_| {
            if bad && r.chance(0.3) {
                r.pick(&[f32::NAN, f32::INFINITY, -1.0, f32::MAX])
            } else {
                r.unit() as f32 * 2.0
            }
        })
        .collect();
    let image = Image::from_channels(
        (w, h),
        SpecificChannels::rgb(|p: Vec2<usize>| {
            let i = 3 * (p.y() * w + p.x());
            (vals[i], vals[i + 1], vals[i + 2])
        }),
    );
    let mut out = std::io::Cursor::new(Vec::new());
    image.write().to_buffered(&mut out).expect("EXR");
    let mut out = out.into_inner();
    // Damage: a data window far larger than the data.
    if r.chance(0.15) {
        if let Some(at) = find(&out, b"dataWindow\0box2i\0") {
            let p = at + b"dataWindow\0box2i\0".len() + 4;
            let big = r.pick(&[i32::MAX, 1 << 20, 100_000, -1]);
            let k = r.below(4);
            out[p + 4 * k..p + 4 * k + 4].copy_from_slice(&big.to_le_bytes());
        }
    }
    out
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// The JPEG of the tests' data, its frame size sometimes changed.
fn jpeg_bytes(r: &mut Rng) -> Vec<u8> {
    let mut out = include_bytes!("../data/python.jpg").to_vec();
    if r.chance(0.2) {
        if let Some(at) = find(&out, &[0xFF, 0xC0]) {
            let (h, w) = r.pick(&[(0xFFFFu16, 0xFFFFu16), (0, 16), (16, 0), (1, 0xFFFF)]);
            out[at + 5..at + 7].copy_from_slice(&h.to_be_bytes());
            out[at + 7..at + 9].copy_from_slice(&w.to_be_bytes());
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Damage to whole files

/// One random edit of a file's bytes: truncation, a deleted, doubled or swapped line, invalid
/// UTF-8, a flipped byte, or inserted deep nesting.
pub fn damage(r: &mut Rng, bytes: &mut Vec<u8>) {
    let n = bytes.len();
    let line_starts: Vec<usize> = std::iter::once(0)
        .chain(
            bytes
                .iter()
                .enumerate()
                .filter(|(_, &b)| b == b'\n')
                .map(|(i, _)| i + 1),
        )
        .filter(|&i| i < n)
        .collect();
    let line_at = |r: &mut Rng| -> (usize, usize) {
        if line_starts.is_empty() {
            return (0, n);
        }
        let i = r.below(line_starts.len());
        let start = line_starts[i];
        let end = line_starts.get(i + 1).copied().unwrap_or(n);
        (start, end)
    };
    let kind = if r.chance(0.1) {
        6 + r.below(2)
    } else {
        r.below(6)
    };
    match kind {
        0 => bytes.truncate(r.below(n + 1)),
        1 => {
            let (s, e) = line_at(r);
            bytes.drain(s..e);
        }
        2 => {
            let (s, e) = line_at(r);
            let line = bytes[s..e].to_vec();
            bytes.splice(s..s, line);
        }
        3 => {
            let (s, e) = line_at(r);
            let line: Vec<u8> = bytes.drain(s..e).collect();
            let at = r.below(bytes.len() + 1);
            bytes.splice(at..at, line);
        }
        4 => {
            let at = r.below(n + 1);
            let junk: &[u8] = r.pick(&[
                &[0xFF, 0xFE][..],
                &[0xC3][..],
                &[0][..],
                b"\r"[..].as_ref(),
                "\u{2028}".as_bytes(),
                b"#"[..].as_ref(),
                b"\n[\n"[..].as_ref(),
                b"=\n"[..].as_ref(),
                b"\"\n"[..].as_ref(),
            ]);
            bytes.splice(at..at, junk.iter().copied());
        }
        5 if n > 0 => {
            let at = r.below(n);
            bytes[at] ^= 1 << r.below(8);
        }
        6 => {
            let depth = r.pick(&[100usize, 10_000, 100_000]);
            let mut s = format!("\nx = {}", "[".repeat(depth));
            if r.chance(0.5) {
                s.push_str(&"]".repeat(depth));
            }
            s.push('\n');
            let at = line_starts
                .get(r.below(line_starts.len().max(1)))
                .copied()
                .unwrap_or(0);
            bytes.splice(at..at, s.into_bytes());
        }
        _ => {
            let depth = r.pick(&[100usize, 10_000]);
            let mut s = String::from("\ny = ");
            s.push_str(&"{ a = ".repeat(depth));
            s.push('1');
            s.push_str(&" }".repeat(depth));
            s.push('\n');
            bytes.extend_from_slice(s.as_bytes());
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Cases

/// The generated case `index` of the stream `seed`; with a non-empty `corpus`, some cases are
/// damaged copies of corpus entries.
pub fn case(seed: u64, index: u64, corpus: &[Case]) -> Case {
    let mut r = Rng::new(seed, index);
    if !corpus.is_empty() && r.chance(0.15) {
        let mut c = corpus[r.below(corpus.len())].clone();
        for _ in 0..r.pick(&[1, 1, 1, 2, 3]) {
            let i = r.below(c.files.len());
            damage(&mut r, &mut c.files[i].1);
        }
        return c;
    }
    let bad = r.pick(&[0.0, 0.02, 0.05, 0.1, 0.2, 0.4]);
    let mut c = Case::default();
    let with_mtl = r.chance(0.8);
    c.set(
        "model.obj",
        obj_file(&mut r, with_mtl.then_some("model.mtl"), bad).into_bytes(),
    );
    if with_mtl && !r.chance(bad * 0.2) {
        c.set("model.mtl", mtl_file(&mut r, bad).into_bytes());
    }
    let two_models = r.chance(0.15);
    if two_models {
        c.set(
            "sub/other.obj",
            obj_file(&mut r, Some("other.mtl"), bad).into_bytes(),
        );
        c.set("sub/other.mtl", mtl_file(&mut r, bad).into_bytes());
    }
    for (name, make) in [
        ("tex.png", png_bytes as fn(&mut Rng) -> Vec<u8>),
        ("tex.exr", exr_bytes),
        ("tex.jpg", jpeg_bytes),
    ] {
        if r.chance(0.5) {
            let mut bytes = make(&mut r);
            if r.chance(0.1) {
                damage(&mut r, &mut bytes);
            }
            c.set(name, bytes);
        }
    }
    if r.chance(0.2) {
        c.entry = "model.obj".into();
    } else {
        let objs: &[&str] = if two_models {
            &["model.obj", "sub/other.obj"]
        } else {
            &["model.obj"]
        };
        let text = scene_file(&mut r, objs, MATERIAL_NAMES, GROUP_NAMES);
        c.set("scene.toml", text.into_bytes());
        c.entry = "scene.toml".into();
    }
    // Text damage on top of the structural kind.
    if r.chance(0.15) {
        for _ in 0..r.int(1, 2) {
            let i = r.below(c.files.len());
            damage(&mut r, &mut c.files[i].1);
        }
    }
    c
}
