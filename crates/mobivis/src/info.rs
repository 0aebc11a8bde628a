//! `mobivis info`: the capability report, and where the datasets are.

use anyhow::Result;
use mobivis_gpu::Gpu;

pub(crate) fn run(json: bool) -> Result<()> {
    if !json {
        // First, so it prints without a GPU too.
        match mobivis_io::data_root() {
            Ok(r) => println!("datasets          {r}"),
            Err(e) => println!("datasets          none: {e}"),
        }
    }
    let gpu = Gpu::from_env()?;
    let c = gpu.capabilities();
    if json {
        println!("{}", serde_json::to_string_pretty(c)?);
        return Ok(());
    }
    let yes = |b: bool| if b { "yes" } else { "no" };
    println!("adapter           {}", c.adapter);
    println!("driver            {} {}", c.driver, c.driver_info);
    println!("backend           {}", c.backend);
    println!("device type       {}", c.device_type);
    println!("tier              {}", c.tier);
    println!("max texture 2D    {}", c.max_texture_2d);
    println!(
        "max texture 3D    {}",
        if c.max_texture_3d == 0 { "none (tier has no 3D textures)".to_string() } else { c.max_texture_3d.to_string() }
    );
    println!("array layers      {}", c.max_texture_array_layers);
    println!("compute           {}", yes(c.compute));
    println!("filterable        {}", c.filterable_formats.join(", "));
    println!("compressed        BC {}, ETC2 {}, ASTC {}", yes(c.bc), yes(c.etc2), yes(c.astc));
    println!("timestamps        {}", yes(c.timestamps));
    Ok(())
}
