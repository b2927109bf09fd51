//! The robot config loader on arbitrary TOML text: never a panic; a config that loads is valid
//! and reads back the same after `to_toml_string`.
#![no_main]

use cpe_protocol::config::RobotConfig;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(cfg) = RobotConfig::from_toml_str(text) else {
        return;
    };
    assert_eq!(cfg.validate(), Ok(()), "a loaded config must be valid");
    let written = cfg
        .to_toml_string()
        .expect("a loaded config can be written as TOML");
    let back = RobotConfig::from_toml_str(&written)
        .unwrap_or_else(|e| panic!("the written config does not load: {e}\n{written}"));
    assert_eq!(
        back, cfg,
        "the config changed through to_toml_string:\n{written}"
    );
});
