//! The README's example game is `examples/minimal.rs`, word for word (the README's Rust
//! blocks are compiled as doctests of this package, so both compile; this keeps them one).

#[test]
fn the_readme_shows_examples_minimal_rs_as_it_is() {
    let readme = std::fs::read_to_string("README.md").unwrap();
    let example = std::fs::read_to_string("examples/minimal.rs").unwrap();
    // Without the file's opening doc comment (the README says it in prose).
    let body: String = example
        .lines()
        .skip_while(|l| l.starts_with("//!") || l.is_empty())
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(body.len() > 500, "no body: {body}");
    let block = format!("```rust,no_run\n{body}```");
    assert!(
        readme.contains(&block),
        "README.md's copy of examples/minimal.rs drifted"
    );
}
