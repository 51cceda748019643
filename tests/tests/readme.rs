//! The spec shown in the README is a valid spec, so the front page never
//! shows users something that does not work.

#[test]
fn readme_spec_example_validates() {
    let readme = std::fs::read_to_string(mpcbf_tests::root().join("README.md")).unwrap();
    let block = readme
        .split("```")
        .skip(1)
        .step_by(2)
        .find(|b| b.trim_start().starts_with("system"))
        .expect("the README shows a spec");
    if let Err(e) = mpcbf_dsl::compile(block, "README.md") {
        panic!("the README's spec does not validate:\n{e}");
    }
}
