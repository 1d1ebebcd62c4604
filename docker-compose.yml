# Placeholder until the stack issue: services, router and volumes come with it.
services: {}
