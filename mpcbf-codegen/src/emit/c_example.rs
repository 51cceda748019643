//! `examples/c/closed_loop.c` and its `Makefile`: the controller in a
//! closed loop on its exact model, from C, over every scenario of the spec.
//! It prints one line per step, `scenario step status u…`, the inputs in
//! `%.17g` (which reads back to the same double), so a test can compare
//! them with the Rust controller's bit for bit.

use mpcbf_dsl::problem::Mode;

use super::c_api::prefix;
use super::c_header;
use crate::lower::Lowered;

/// The example's path inside a generated crate.
pub const PATH: &str = "examples/c/closed_loop.c";

/// The Makefile's path inside a generated crate.
pub const MAKEFILE: &str = "examples/c/Makefile";

/// A C double literal that reads back to `x` (finite: scenarios are
/// validated).
fn c_double(x: f64) -> String {
    let s = format!("{x:?}");
    if s.contains(['.', 'e', 'i', 'N']) {
        s
    } else {
        format!("{s}.0")
    }
}

fn c_array(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| c_double(*x)).collect();
    format!("{{{}}}", items.join(", "))
}

/// The C source.
pub fn source(l: &Lowered, spec_label: &str) -> String {
    let p = prefix(&l.name);
    let up = p.to_ascii_uppercase();
    let d = l.dims;
    let mut rows = Vec::new();
    for s in &l.scenarios {
        let filter = s.mode == Mode::Filter;
        let reference = s.reference_input.clone().unwrap_or_else(|| vec![0.0; d.nu]);
        rows.push(format!(
            "    {{\"{}\", {}, {}, {}, {}}},",
            s.name,
            filter as u8,
            s.steps,
            c_array(&s.x0),
            c_array(&reference)
        ));
    }
    if rows.is_empty() {
        // C99 has no empty initializer: a scenario of no steps.
        rows.push(format!(
            "    {{\"none\", 0, 0, {}, {}}},",
            c_array(&vec![0.0; d.nx]),
            c_array(&vec![0.0; d.nu])
        ));
    }
    let header = c_header::path(l);
    let header_name = header.trim_start_matches("include/");
    format!(
        r#"/* {marker} */
/*
 * The `{name}` controller in a closed loop on its exact model, from C: every
 * scenario of {spec_label}, each from a freshly initialized controller in
 * static storage, as firmware would place it. Prints one line per step,
 *   scenario step status u_0 ... u_{{NU-1}}
 * with the inputs in %.17g, which reads back to the same double.
 * Exit status: 0 when every call succeeded, 1 otherwise.
 *
 * Build: `cargo build --release` in the crate, then `make -C examples/c`
 * (see the Makefile), or link {header} and the static library yourself.
 */
#include <stdio.h>
#include <string.h>

#include "{header_name}"

struct scenario {{
    const char *name;
    int filter;
    unsigned steps;
    double x0[{up}_NX];
    double u_ref[{up}_NU];
}};

static const struct scenario SCENARIOS[] = {{
{rows}
}};

/* Static storage: no heap, placed and aligned by the compiler. */
static {p}_controller controller;

int main(void) {{
    size_t i;
    unsigned k;
    int j;
    if ({p}_storage_size() > {up}_STORAGE_SIZE || {p}_storage_align() > {up}_STORAGE_ALIGN) {{
        fprintf(stderr, "the header's storage is smaller than the library's\n");
        return 1;
    }}
    if (strcmp({p}_spec_sha256(), {up}_SPEC_SHA256) != 0) {{
        fprintf(stderr, "the header and the library come from different specs\n");
        return 1;
    }}
    for (i = 0; i < sizeof SCENARIOS / sizeof SCENARIOS[0]; i++) {{
        const struct scenario *s = &SCENARIOS[i];
        double x[{up}_NX];
        double u[{up}_NU];
        if ({p}_init(&controller, NULL) != {up}_OK) {{
            fprintf(stderr, "init failed\n");
            return 1;
        }}
        memcpy(x, s->x0, sizeof x);
        for (k = 0; k < s->steps; k++) {{
            {p}_status status = s->filter ? {p}_filter(&controller, x, s->u_ref, u)
                                          : {p}_step(&controller, x, u);
            if (status > {up}_INVALID_STATE) {{
                fprintf(stderr, "%s step %u: API error %d\n", s->name, k, (int)status);
                return 1;
            }}
            printf("%s %u %d", s->name, k, (int)status);
            for (j = 0; j < {up}_NU; j++) {{
                printf(" %.17g", u[j]);
            }}
            printf("\n");
            if ({p}_model_step(x, u, x) != {up}_OK) {{
                fprintf(stderr, "model step failed\n");
                return 1;
            }}
        }}
    }}
    return 0;
}}
"#,
        marker = super::generated_marker(spec_label),
        name = l.name,
        rows = rows.join("\n"),
    )
}

/// The Makefile: the example against the crate's static library.
pub fn makefile(l: &Lowered, spec_label: &str) -> String {
    let lib = format!("lib{}.a", mpcbf_dsl::naming::crate_name(&l.name));
    format!(
        "# {marker}\n\
         # The C closed loop against the controller's static library. First\n\
         # `cargo build --release` in the crate: it writes release/{lib}\n\
         # under target/, or under $CARGO_TARGET_DIR when that is set (a\n\
         # relative one counts from the crate, as cargo counts it).\n\
         CC ?= cc\n\
         CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic\n\
         TARGET_DIR := $(if $(filter /%,$(CARGO_TARGET_DIR)),$(CARGO_TARGET_DIR),../../$(or $(CARGO_TARGET_DIR),target))\n\
         LIB ?= $(TARGET_DIR)/release/{lib}\n\
         \n\
         closed_loop: closed_loop.c ../../{header} $(LIB)\n\
         \t$(CC) $(CFLAGS) -I../../include -o $@ closed_loop.c $(LIB)\n\
         \n\
         clean:\n\
         \trm -f closed_loop\n\
         \n\
         .PHONY: clean\n",
        marker = super::generated_marker(spec_label),
        header = c_header::path(l),
    )
}

/// Where the CMake package config goes in the crate, for a crate named
/// `crate_name`: `cmake/<crate>Config.cmake`, which `find_package` finds with
/// the crate (or `cmake/`) on `CMAKE_PREFIX_PATH` or as `<crate>_DIR`.
pub fn cmake_config_path(crate_name: &str) -> String {
    format!("cmake/{crate_name}Config.cmake")
}

/// The CMake package config: `find_package(<crate>)` imports
/// `<crate>::<crate>`, the static library `cargo build --release` writes
/// (under `$CARGO_TARGET_DIR` when set, a relative one counted from the
/// crate, as cargo counts it), with the header's directory, and builds it
/// with cargo before anything that links it (cargo is incremental: a
/// no-op when nothing changed).
pub fn cmake_config(l: &Lowered, spec_label: &str) -> String {
    let name = mpcbf_dsl::naming::crate_name(&l.name);
    format!(
        "# {marker}\n\
         # find_package({name}) imports {name}::{name}: the controller's static\n\
         # library and its header ({header}). Put this crate (or its cmake/\n\
         # folder) on CMAKE_PREFIX_PATH, or set {name}_DIR to cmake/, then\n\
         #   target_link_libraries(firmware PRIVATE {name}::{name})\n\
         # The library is built with `cargo build --release` before anything\n\
         # that links it.\n\
         get_filename_component(_{name}_root \"${{CMAKE_CURRENT_LIST_DIR}}/..\" ABSOLUTE)\n\
         if(DEFINED ENV{{CARGO_TARGET_DIR}} AND NOT \"$ENV{{CARGO_TARGET_DIR}}\" STREQUAL \"\")\n\
         \x20 get_filename_component(_{name}_target \"$ENV{{CARGO_TARGET_DIR}}\" ABSOLUTE BASE_DIR \"${{_{name}_root}}\")\n\
         else()\n\
         \x20 set(_{name}_target \"${{_{name}_root}}/target\")\n\
         endif()\n\
         set(_{name}_lib \"${{_{name}_target}}/release/lib{name}.a\")\n\
         if(NOT TARGET {name}::{name})\n\
         \x20 find_program({name}_CARGO cargo REQUIRED)\n\
         \x20 add_custom_target({name}_cargo_build\n\
         \x20   COMMAND \"${{{name}_CARGO}}\" build --release\n\
         \x20   WORKING_DIRECTORY \"${{_{name}_root}}\"\n\
         \x20   BYPRODUCTS \"${{_{name}_lib}}\"\n\
         \x20   COMMENT \"cargo build --release ({name})\"\n\
         \x20   VERBATIM)\n\
         \x20 add_library({name}::{name} STATIC IMPORTED)\n\
         \x20 set_target_properties({name}::{name} PROPERTIES\n\
         \x20   IMPORTED_LOCATION \"${{_{name}_lib}}\"\n\
         \x20   INTERFACE_INCLUDE_DIRECTORIES \"${{_{name}_root}}/include\")\n\
         \x20 add_dependencies({name}::{name} {name}_cargo_build)\n\
         endif()\n\
         set({name}_FOUND TRUE)\n",
        marker = super::generated_marker(spec_label),
        header = c_header::path(l),
    )
}
