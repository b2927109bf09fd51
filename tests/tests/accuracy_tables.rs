//! The accuracy tables in the docs are the committed results file, rendered: no figure in
//! `README.md` or `docs/accuracy.md` between the generated markers can drift from
//! `docs/accuracy/results.json` (`cargo bench -p cpe-tests --bench accuracy` writes both). No
//! simulation runs here.

use cpe_tests::net::workspace_root;
use cpe_tools::accuracy::{self, Results};

fn read(rel: &str) -> String {
    let path = workspace_root().join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

#[test]
fn the_docs_tables_are_the_committed_results() {
    let results = Results::from_json(&read(accuracy::RESULTS_PATH))
        .unwrap_or_else(|e| panic!("{} does not parse: {e}", accuracy::RESULTS_PATH));
    assert!(
        accuracy::TABLE_SETS
            .iter()
            .any(|s| results.sets.contains_key(*s)),
        "the results file holds none of the sets the docs show"
    );
    let table = accuracy::render(&results);
    for doc in accuracy::TABLE_DOCS {
        let text = read(doc);
        let region = accuracy::region(&text).unwrap_or_else(|e| panic!("{doc}: {e}"));
        assert_eq!(
            region,
            table,
            "{doc}'s generated table is not what {} renders to: run the accuracy bench, or \
             splice the table again",
            accuracy::RESULTS_PATH
        );
    }
}

#[test]
fn every_set_in_the_results_names_its_commit_date_and_seeds() {
    let results = Results::from_json(&read(accuracy::RESULTS_PATH)).expect("parses");
    for (name, set) in &results.sets {
        assert!(
            !set.commit.is_empty() && set.commit != "unknown",
            "{name}: commit"
        );
        assert_eq!(set.date.len(), 10, "{name}: date {}", set.date);
        assert!(!set.seeds.is_empty(), "{name}: seeds");
        assert!(!set.scenarios.is_empty(), "{name}: scenarios");
        for sc in &set.scenarios {
            assert!(
                sc.pipelines.contains_key(&set.default_pipeline),
                "{name}/{}: no {} figures",
                sc.id,
                set.default_pipeline
            );
        }
    }
}
