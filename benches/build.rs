//! Compiles the echo service of the gRPC benchmarks (`proto/ltrmpc_bench/v1/echo.proto`) with
//! protox; its messages are ltrmpc's own (`ltrmpc_proto::v1`).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let proto = "ltrmpc_bench/v1/echo.proto";
    println!("cargo:rerun-if-changed=proto/{proto}");
    println!("cargo:rerun-if-changed=../proto/ltrmpc/v1/ltrmpc.proto");
    let mut fds = protox::compile([proto], ["proto", "../proto"])?;
    // generate the echo service only: the messages come from ltrmpc-proto
    fds.file.retain(|f| f.name() == proto);
    tonic_prost_build::configure()
        .build_server(true)
        .build_client(true)
        .extern_path(".ltrmpc.v1", "::ltrmpc_proto::v1")
        .compile_fds(fds)?;
    Ok(())
}
