//! `embex_io::pickle::parse`: any bytes through the pickle stack machine, then numpy decoding
//! of every object found; never a panic, never code run.
#![no_main]
use embex_io::pickle::Value;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fn walk(v: &Value) {
    let _ = v.ndarray(Path::new("fuzz.pkl"));
    let _ = v.as_f64();
    let _ = v.get("low");
    match v {
        Value::List(items) | Value::Tuple(items) | Value::Set(items) => items.iter().for_each(walk),
        Value::Dict(d) => d.iter().for_each(|(k, x)| {
            walk(k);
            walk(x)
        }),
        Value::Object(o) => {
            walk(&o.callable);
            walk(&o.args);
            o.state.iter().for_each(walk);
            o.list_items.iter().for_each(walk);
        }
        Value::Persistent(p) => walk(p),
        _ => {}
    }
}

fuzz_target!(|data: &[u8]| {
    if let Ok(v) = embex_io::pickle::parse(Path::new("fuzz.pkl"), data) {
        walk(&v);
    }
});
