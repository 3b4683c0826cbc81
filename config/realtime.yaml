# What every node of a realtime graph started by hand takes besides its own <node>.yaml
# (docs/running.md, "The five nodes one by one"):
#   .venv/bin/<node> --ros-args --params-file config/<node>.yaml \
#       --params-file config/realtime.yaml -p use_sim_time:=true -p mode:=realtime
# realtime_priority: the SCHED_FIFO priority of each process's loop thread, as ros2_control
# runs its loop. Five processes on two cores wake together at every 5 ms tick; under the
# normal scheduler a walk's steps started late by tens of percent and its commands came late
# (docs/performance.md). Without the permission (rtprio limit, CAP_SYS_NICE) a node warns
# and runs on the normal scheduler.
/**:
  ros__parameters:
    realtime_priority: 80
    # idle CPUs poll instead of halting while the node runs (/dev/cpu_dma_latency), as the
    # graph's own realtime runs ask (hrp2_suspension/graph.py)
    cpu_latency_us: 0
