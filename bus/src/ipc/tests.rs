use super::*;

#[test]
fn the_shipped_config_is_valid_and_misspelt_keys_are_named() {
    let shipped = include_str!("../../../broker-config/iceoryx2.toml");
    validate_config_text(shipped).unwrap();
    let e = validate_config_text("[global]\nprefx = \"x\"\n").unwrap_err();
    assert!(e.contains("global.prefx"), "{e}");
    let e = validate_config_text("[defaults.publish-subscribe]\nhistory-size = 7\n").unwrap_err();
    assert!(e.contains("defaults.publish-subscribe.history-size"), "{e}");
    assert!(
        validate_config_text("[defaults.publish-subscribe]\npublisher-history-size = 7\n").is_ok()
    );
}
