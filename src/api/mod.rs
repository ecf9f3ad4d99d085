//! Transports: thin translations between the wire and [`crate::service`].

pub mod rest;
