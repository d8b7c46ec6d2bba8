# bag_player: publishes a bag's topics with the recorded types and timing, as live data.
/**:
  ros__parameters:
    bag: ""                    # bag folder or lone .mcap (required: give it with -p bag:=PATH)
    # topics: [...]            # only these topics (not set by default: every topic of the bag)
    rate: 1.0                  # time scale [0.01, 100] (2.0 plays twice as fast)
    loop: false                # start over at the end
    start_paused: false        # wait for ~/play instead of playing at once
    qos_depth: 1000            # publisher history depth [1, 100000]
    reliability: recorded      # recorded | reliable | best_effort
    exit_when_done: false      # leave (exit code 0) one second after the end
    wait_for_subscribers: 0    # before playing, wait for this many subscriptions per topic [0, 100]
    restamp: false             # shift header stamps to the playback time
