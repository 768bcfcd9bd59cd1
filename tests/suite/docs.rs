//! The documentation's relative links: every file a link in README.md or docs/*.md names
//! exists, and every `#anchor` is a heading of its target (GitHub's slugs).

use pulldown_cmark::{Event, LinkType, Options, Parser, Tag, TagEnd};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// What a Markdown file links to, and the anchors its headings give.
struct Document {
    links: Vec<String>,
    anchors: BTreeSet<String>,
}

fn parse(text: &str) -> Document {
    let mut links = Vec::new();
    let mut anchors = BTreeSet::new();
    let mut heading: Option<String> = None;
    for event in Parser::new_ext(text, Options::ENABLE_TABLES) {
        match event {
            Event::Start(Tag::Link {
                link_type,
                dest_url,
                ..
            })
            | Event::Start(Tag::Image {
                link_type,
                dest_url,
                ..
            }) if link_type != LinkType::Email => links.push(dest_url.to_string()),
            Event::Start(Tag::Heading { .. }) => heading = Some(String::new()),
            Event::Text(part) | Event::Code(part) => {
                if let Some(title) = heading.as_mut() {
                    title.push_str(&part);
                }
            }
            Event::End(TagEnd::Heading(_)) => {
                let slug = slug(&heading.take().unwrap_or_default());
                // A repeated heading's anchor gets -1, -2, ... as GitHub numbers them.
                let unique = (0..)
                    .map(|n| match n {
                        0 => slug.clone(),
                        n => format!("{slug}-{n}"),
                    })
                    .find(|candidate| !anchors.contains(candidate))
                    .expect("an unused suffix");
                anchors.insert(unique);
            }
            _ => {}
        }
    }
    Document { links, anchors }
}

/// GitHub's anchor for a heading: lower case, punctuation other than '-' and '_' dropped,
/// spaces turned into '-'.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || matches!(c, '-' | '_' | ' '))
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// README.md and every docs/*.md.
fn documentation(root: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .expect("docs/")
        .map(|entry| entry.expect("a docs/ entry").path())
        .filter(|path| path.extension().is_some_and(|ext| ext == "md"))
        .collect();
    files.sort();
    files.insert(0, root.join("README.md"));
    files
}

/// What checking one link found.
enum Link {
    /// It leaves the repository (http, https, mailto): not checked.
    Outside,
    Resolves,
    Broken(String),
}

fn check(root: &Path, file: &Path, link: &str) -> Link {
    if ["http://", "https://", "mailto:"]
        .iter()
        .any(|scheme| link.starts_with(scheme))
    {
        return Link::Outside;
    }
    let (target, anchor) = link.split_once('#').unwrap_or((link, ""));
    let target = match target {
        "" => file.to_path_buf(),
        absolute if absolute.starts_with('/') => root.join(&absolute[1..]),
        relative => file.parent().expect("a file's folder").join(relative),
    };
    let shown = target.strip_prefix(root).unwrap_or(&target).display();
    if !target.exists() {
        return Link::Broken(format!("no file {shown}"));
    }
    if anchor.is_empty() {
        return Link::Resolves;
    }
    if target.extension().is_none_or(|ext| ext != "md") {
        return Link::Broken(format!("#{anchor} in {shown}, which has no headings"));
    }
    if parse(&read(&target)).anchors.contains(anchor) {
        Link::Resolves
    } else {
        Link::Broken(format!("no heading with the anchor #{anchor} in {shown}"))
    }
}

#[test]
fn every_relative_link_of_the_documentation_resolves() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the workspace");
    let mut checked = 0;
    let mut problems = Vec::new();
    for file in documentation(root) {
        for link in parse(&read(&file)).links {
            match check(root, &file, &link) {
                Link::Outside => {}
                Link::Resolves => checked += 1,
                Link::Broken(problem) => {
                    let name = file.strip_prefix(root).unwrap_or(&file);
                    problems.push(format!("{}: ({link}): {problem}", name.display()))
                }
            }
        }
    }
    assert!(
        problems.is_empty(),
        "broken links:\n{}",
        problems.join("\n")
    );
    // The README links its chapters and figures: a parse that found none is wrong.
    assert!(checked >= 20, "only {checked} relative links found");
}

#[test]
fn anchors_follow_githubs_slugs() {
    let doc = parse(
        "# Beyond one machine (Zenoh)\n## Is the firefly worth it?\n## `it2track run`: the \
         pipeline\n## Notes\n## Notes\n## snake_case and dashes - here\n",
    );
    let expected = [
        "beyond-one-machine-zenoh",
        "is-the-firefly-worth-it",
        "it2track-run-the-pipeline",
        "notes",
        "notes-1",
        "snake_case-and-dashes---here",
    ];
    assert_eq!(
        doc.anchors,
        expected
            .iter()
            .map(|s| s.to_string())
            .collect::<BTreeSet<_>>()
    );
    let doc = parse("[a](x.md#y) ![b](figures/c.png) <https://example.org> <a@b.org>");
    assert_eq!(
        doc.links,
        ["x.md#y", "figures/c.png", "https://example.org"]
    );
}
