//! Helpers shared by the tests in this folder.

#![allow(dead_code)]

pub mod source;
