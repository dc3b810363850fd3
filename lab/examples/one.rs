fn main() {
    let args: Vec<String> = std::env::args().collect();
    let req = teleop_lab::LabRequest {
        scenarios: args[1..].iter().map(Into::into).collect(),
        out: std::env::var("OUT")
            .unwrap_or("/tmp/probe/out".into())
            .into(),
        seed: None,
        progress: true,
    };
    let t = std::time::Instant::now();
    match teleop_lab::run(&req) {
        Ok(r) => println!("{}", r.table),
        Err(e) => println!("ERROR {e}"),
    }
    println!("wall {:?}", t.elapsed());
}
